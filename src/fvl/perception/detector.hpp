#pragma once
// A vehicle detector: a YOLO-style ONNX model (YOLOX, YOLOv5/v7 or YOLOv8/v11 export) run through
// OpenCV's dnn module. Letterbox to the network's square input, forward, decode, per-class
// (class-aware) non-maximum suppression, keep the vehicle classes.
//
// Output layouts decoded (the batch dimension first, size 1; K classes, 80 for COCO):
// - YOLOX (Megvii's export, e.g. the shipped models/yolox-nano): (1, N, 5 + K) raw grid rows
//   [tx, ty, tw, th, objectness, class scores...] with sigmoids applied to the scores only;
//   N = sum over the strides s = 8, 16, 32 of (S / s)^2 for input size S (3549 at 416), each
//   grid row-major. Decoded cx = (tx + gx) s, cy = (ty + gy) s, w = exp(tw) s, h = exp(th) s.
//   Input: BGR 0..255, the image at the top-left of the S x S square filled with 114.
// - YOLOv5/v7: (1, N, 5 + K) decoded rows [cx, cy, w, h, objectness, class scores...];
// - YOLOv8/v11: (1, 4 + K, N), i.e. rows [cx, cy, w, h, class scores...] transposed, no objectness.
//   Input of both: RGB 0..1, the image centred in the square filled with 114.
// Boxes in input pixels (of the letterboxed image). The score is objectness x the best class
// score (YOLOX, v5) or the best class score (v8). YoloLayout::Auto tells the layouts apart by the
// tensor's shape: N rows of the YOLOX grid count for the input size and 5 + K columns is YOLOX
// (an anchor-free model with decoded rows of that count, YOLOv6, needs --layout yolov5).

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/core/setting.hpp"
#include "fvl/data/detections.hpp"

namespace fvl {
class Progress;
}

namespace fvl::perception {

enum class YoloLayout { Auto, Yolox, V5, V8 };
/// "auto", "yolox", "yolov5", "yolov8" (also "v5", "v8"); InputError naming `where` otherwise.
YoloLayout parse_yolo_layout(const std::string& s, const std::string& where = setting("layout"));
std::string to_string(YoloLayout layout);

struct DetectorOptions {
  std::filesystem::path model;  ///< .onnx
  YoloLayout layout = YoloLayout::Auto;
  /// Square network input; 0: YOLOX's 416 when the model gives YOLOX rows at 416 (Detector probes
  /// it once), else 640 (the YOLOv5/v8 exports' size).
  int input_size = 0;
  int num_classes = 80;  ///< K
  double score_threshold = 0.25;
  double nms_iou = 0.45;  ///< NMS between boxes of one class only (class-aware)
  /// Classes kept; COCO's vehicles: car 2, bus 5, truck 7 (motorcycle 3 on request). Empty keeps all.
  std::vector<int> classes{2, 5, 7};
  /// Letterbox to the smallest rectangle of whole strides (32 px) that holds the scaled image
  /// instead of the input_size square (YOLOv5's rectangular inference): a 1242 x 375 KITTI frame
  /// at 416 is a 416 x 128 input, a third of the square's pixels and work, and the network sees
  /// the same image (it is fully convolutional; the square's extra rows are grey padding).
  bool rect = false;
};

/// The YOLOX grid rows for an input of `size`: sum of (size / s)^2 over s = 8, 16, 32; and for a
/// `width` x `height` input: sum of (width / s) (height / s).
int yolox_rows(int size);
int yolox_rows(int width, int height);

/// The layout of an output tensor (1, a, b) for an input of `input_size` (or `width` x `height`)
/// and K classes, as the header comment says; std::invalid_argument for a tensor of no layout.
YoloLayout detect_yolo_layout(const cv::Mat& output, int input_size, int num_classes);
YoloLayout detect_yolo_layout(const cv::Mat& output, int width, int height, int num_classes);

/// How an image maps into the letterboxed network input: input = image * scale + pad.
struct Letterbox {
  double scale = 1, pad_x = 0, pad_y = 0;
  /// The network input's size (0: the input_size square).
  int input_width = 0, input_height = 0;
  /// The box back in image pixels.
  Box to_image(const Box& input_box) const {
    return {(input_box.cx - pad_x) / scale, (input_box.cy - pad_y) / scale, input_box.w / scale, input_box.h / scale};
  }
};
/// Centred (YOLOv5/v8) or at the top-left (YOLOX, `top_left`).
Letterbox letterbox_for(int width, int height, int size, bool top_left = false);
/// The image resized (aspect kept) and padded with grey 114 to size x size, BGR; with `rect`, to
/// the smallest multiple of `stride` in each direction that holds the resized image.
cv::Mat letterbox(const cv::Mat& image, int size, Letterbox& lb, bool top_left = false, bool rect = false,
                  int stride = 32);

/// Decodes a raw output tensor (see the header comment; options.layout, Auto by shape with
/// options.input_size, which must then be set) into detections in image pixels, after the score
/// threshold, the class filter and per-class NMS. Throws std::invalid_argument for a tensor of
/// no layout, or not of the layout asked for.
std::vector<Detection> decode_yolo(const cv::Mat& output, const Letterbox& lb, const DetectorOptions& options,
                                   int frame, int image_width, int image_height);

/// Greedy non-maximum suppression: indices kept, by decreasing score.
std::vector<int> non_maximum_suppression(const std::vector<Box>& boxes, const std::vector<double>& scores, double iou_max);

class Detector {
 public:
  /// Loads the model; InputError naming the file if it cannot.
  explicit Detector(DetectorOptions options);
  ~Detector();
  Detector(Detector&&) noexcept;
  Detector& operator=(Detector&&) noexcept;
  /// Detections in `image` (BGR or grey 8-bit), `frame` their frame number.
  std::vector<Detection> detect(const cv::Mat& image, int frame);
  /// The options with the layout and input size resolved (never Auto or 0).
  const DetectorOptions& options() const { return options_; }

 private:
  struct Impl;
  DetectorOptions options_;
  std::unique_ptr<Impl> impl_;
};

/// The model `fvl detect` and `fvl extract` use: `model` when given, else
/// core/paths.hpp's default_detector_model(). InputError naming `option` when that is absent.
std::filesystem::path resolve_detector_model(const std::filesystem::path& model, const std::string& option = setting("model"));

class FrameSource;
/// Runs the detector on every frame of `frames` in order (frame numbers the source's), advancing
/// `progress` by one per frame.
std::vector<Detection> detect_frames(Detector& detector, FrameSource& frames, Progress* progress = nullptr);

}  // namespace fvl::perception

#pragma once
// A vehicle detector the user supplies: a YOLO-style ONNX model (YOLOv5/v7 or YOLOv8/v11 export)
// run through OpenCV's dnn module. Letterbox to the network's square input, forward, decode,
// per-class non-maximum suppression, keep the vehicle classes.
//
// Output layouts decoded (the batch dimension first, size 1):
// - YOLOv5/v7: (1, N, 5 + K) rows [cx, cy, w, h, objectness, class scores...];
// - YOLOv8/v11: (1, 4 + K, N), i.e. rows [cx, cy, w, h, class scores...] transposed, no objectness.
// Boxes in input pixels (of the letterboxed image). The layout is told apart by K, the number of
// classes (80 for COCO).

#include <filesystem>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/data/detections.hpp"

namespace fvl::perception {

struct DetectorOptions {
  std::filesystem::path model;  ///< .onnx
  int input_size = 640;         ///< square network input
  int num_classes = 80;         ///< K
  double score_threshold = 0.25;
  double nms_iou = 0.45;
  /// Classes kept; COCO's vehicles: car 2, motorcycle 3, bus 5, truck 7. Empty keeps all.
  std::vector<int> classes{2, 3, 5, 7};
};

/// How an image maps into the letterboxed network input: input = image * scale + pad.
struct Letterbox {
  double scale = 1, pad_x = 0, pad_y = 0;
  /// The box back in image pixels.
  Box to_image(const Box& input_box) const {
    return {(input_box.cx - pad_x) / scale, (input_box.cy - pad_y) / scale, input_box.w / scale, input_box.h / scale};
  }
};
Letterbox letterbox_for(int width, int height, int size);
/// The image resized (aspect kept) and padded with grey 114 to size x size, BGR.
cv::Mat letterbox(const cv::Mat& image, int size, Letterbox& lb);

/// Decodes a raw output tensor (see the header comment) into detections in image pixels, after
/// the score threshold, the class filter and per-class NMS. Throws std::invalid_argument for a
/// tensor of neither layout.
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
  std::vector<Detection> detect(const cv::Mat& image, int frame);

 private:
  struct Impl;
  DetectorOptions options_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fvl::perception

#include "fvl/perception/detector.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <numeric>
#include <stdexcept>

#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/perception/frame_source.hpp"

namespace fvl::perception {

YoloLayout parse_yolo_layout(const std::string& s, const std::string& where) {
  if (s == "auto") return YoloLayout::Auto;
  if (s == "yolox") return YoloLayout::Yolox;
  if (s == "yolov5" || s == "v5" || s == "yolov7") return YoloLayout::V5;
  if (s == "yolov8" || s == "v8" || s == "yolov11") return YoloLayout::V8;
  throw InputError(where, "unknown YOLO output layout '" + s + "' (auto, yolox, yolov5, yolov8)");
}

std::string to_string(YoloLayout layout) {
  switch (layout) {
    case YoloLayout::Yolox: return "yolox";
    case YoloLayout::V5: return "yolov5";
    case YoloLayout::V8: return "yolov8";
    default: return "auto";
  }
}

namespace {
constexpr int kYoloxStrides[3] = {8, 16, 32};
}  // namespace

int yolox_rows(int size) { return yolox_rows(size, size); }

int yolox_rows(int width, int height) {
  int n = 0;
  for (int s : kYoloxStrides) n += (width / s) * (height / s);
  return n;
}

YoloLayout detect_yolo_layout(const cv::Mat& output, int input_size, int num_classes) {
  return detect_yolo_layout(output, input_size, input_size, num_classes);
}

YoloLayout detect_yolo_layout(const cv::Mat& output, int width, int height, int num_classes) {
  if (output.depth() != CV_32F || output.dims != 3 || output.size[0] != 1)
    throw std::invalid_argument("decode_yolo: expected a float (1, rows, columns) tensor");
  const int a = output.size[1], b = output.size[2], K = num_classes;
  if (b == 5 + K && width > 0 && height > 0 && a == yolox_rows(width, height)) return YoloLayout::Yolox;
  if (b == 5 + K) return YoloLayout::V5;
  if (a == 4 + K || b == 4 + K) return YoloLayout::V8;
  throw std::invalid_argument("decode_yolo: output (1, " + std::to_string(a) + ", " + std::to_string(b) +
                              ") is neither (1, N, 5 + K) nor (1, 4 + K, N) for K = " + std::to_string(K));
}

Letterbox letterbox_for(int width, int height, int size, bool top_left) {
  Letterbox lb;
  lb.scale = std::min(double(size) / width, double(size) / height);
  lb.pad_x = top_left ? 0 : 0.5 * (size - width * lb.scale);
  lb.pad_y = top_left ? 0 : 0.5 * (size - height * lb.scale);
  return lb;
}

cv::Mat letterbox(const cv::Mat& image, int size, Letterbox& lb, bool top_left, bool rect, int stride) {
  lb = letterbox_for(image.cols, image.rows, size, top_left);
  cv::Mat bgr = image;
  if (image.channels() == 1) cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  int out_w = size, out_h = size;
  if (rect) {
    // The scaled image rounded up to whole strides; centred padding shrinks to what is left.
    const auto whole = [&](double v) { return std::min(size, stride * static_cast<int>(std::ceil(v / stride - 1e-9))); };
    out_w = whole(image.cols * lb.scale);
    out_h = whole(image.rows * lb.scale);
    if (!top_left) {
      lb.pad_x = 0.5 * (out_w - image.cols * lb.scale);
      lb.pad_y = 0.5 * (out_h - image.rows * lb.scale);
    }
    lb.input_width = out_w;
    lb.input_height = out_h;
  }
  cv::Mat out(out_h, out_w, CV_8UC3, cv::Scalar(114, 114, 114));
  // Centred: resize to the rounded scaled size and place it at the (rounded) padding; the mapping
  // uses the same scale and padding, so a box maps back to within half a pixel. Top-left: as
  // YOLOX's own pre-processing, the size truncated (int(w r)) and the box divided by r.
  const double sw = image.cols * lb.scale, sh = image.rows * lb.scale;
  const int w = std::clamp(static_cast<int>(top_left ? std::floor(sw + 1e-9) : std::lround(sw)), 1, size);
  const int h = std::clamp(static_cast<int>(top_left ? std::floor(sh + 1e-9) : std::lround(sh)), 1, size);
  const int x0 = static_cast<int>(std::lround(lb.pad_x - 0.01)), y0 = static_cast<int>(std::lround(lb.pad_y - 0.01));
  cv::Mat resized;
  cv::resize(bgr, resized, {w, h}, 0, 0, cv::INTER_LINEAR);
  resized.copyTo(out(cv::Rect(x0, y0, std::min(w, out_w - x0), std::min(h, out_h - y0))));
  lb.pad_x = x0;
  lb.pad_y = y0;
  return out;
}

std::vector<int> non_maximum_suppression(const std::vector<Box>& boxes, const std::vector<double>& scores, double iou_max) {
  std::vector<int> order(boxes.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return scores[a] > scores[b]; });
  std::vector<int> keep;
  std::vector<char> removed(boxes.size(), 0);
  for (int i : order) {
    if (removed[i]) continue;
    keep.push_back(i);
    for (int j : order)
      if (!removed[j] && j != i && iou(boxes[i], boxes[j]) > iou_max) removed[j] = 1;
  }
  return keep;
}

std::vector<Detection> decode_yolo(const cv::Mat& output, const Letterbox& lb, const DetectorOptions& options,
                                   int frame, int image_width, int image_height) {
  const int in_w = lb.input_width > 0 ? lb.input_width : options.input_size;
  const int in_h = lb.input_height > 0 ? lb.input_height : options.input_size;
  const YoloLayout found = detect_yolo_layout(output, in_w, in_h, options.num_classes);
  YoloLayout layout = options.layout == YoloLayout::Auto ? found : options.layout;
  // A YOLOX tensor has the v5 shape; one asked for as YOLOX must have its grid's row count.
  if (layout == YoloLayout::Yolox && found != YoloLayout::Yolox)
    throw std::invalid_argument("decode_yolo: a YOLOX output at input " + std::to_string(in_w) + " x " +
                                std::to_string(in_h) + " has " + std::to_string(yolox_rows(in_w, in_h)) +
                                " rows of 5 + K, got (1, " + std::to_string(output.size[1]) + ", " +
                                std::to_string(output.size[2]) + ")");
  if (layout == YoloLayout::V5 && found == YoloLayout::V8)
    throw std::invalid_argument("decode_yolo: a YOLOv5 output has 5 + K columns");
  if (layout == YoloLayout::V8 && found != YoloLayout::V8)
    throw std::invalid_argument("decode_yolo: a YOLOv8 output is (1, 4 + K, N) or (1, N, 4 + K)");
  const int a = output.size[1], b = output.size[2], K = options.num_classes;
  const bool objectness = layout != YoloLayout::V8;
  const bool transposed = layout == YoloLayout::V8 && a == 4 + K && b != 4 + K;
  const int n = transposed ? b : a;
  const float* data = output.ptr<float>();
  auto at = [&](int row, int col) { return transposed ? data[col * b + row] : data[row * b + col]; };
  // YOLOX: the row's grid cell and stride.
  auto raw_box = [&](int i) -> Box {
    if (layout != YoloLayout::Yolox) return {at(i, 0), at(i, 1), at(i, 2), at(i, 3)};
    int r = i;
    for (int s : kYoloxStrides) {
      const int gw = in_w / s, gh = in_h / s;
      if (r < gw * gh) {
        const int gx = r % gw, gy = r / gw;
        return {(at(i, 0) + gx) * s, (at(i, 1) + gy) * s, std::exp(double(at(i, 2))) * s,
                std::exp(double(at(i, 3))) * s};
      }
      r -= gw * gh;
    }
    return {};  // unreachable: n == yolox_rows
  };

  std::map<int, std::pair<std::vector<Box>, std::vector<double>>> by_class;
  for (int i = 0; i < n; ++i) {
    // The score is at most the objectness: most rows end here.
    if (objectness && at(i, 4) < options.score_threshold) continue;
    const int first_class = objectness ? 5 : 4;
    int best = 0;
    float best_score = at(i, first_class);
    for (int k = 1; k < K; ++k)
      if (at(i, first_class + k) > best_score) {
        best_score = at(i, first_class + k);
        best = k;
      }
    const double score = objectness ? double(best_score) * at(i, 4) : best_score;
    if (score < options.score_threshold) continue;
    if (!options.classes.empty() && std::find(options.classes.begin(), options.classes.end(), best) == options.classes.end())
      continue;
    const Box box = lb.to_image(raw_box(i));
    // Clip to the image: the network may place a box over the padding.
    const double x1 = std::clamp(box.x1(), 0.0, double(image_width)), x2 = std::clamp(box.x2(), 0.0, double(image_width));
    const double y1 = std::clamp(box.y1(), 0.0, double(image_height)), y2 = std::clamp(box.y2(), 0.0, double(image_height));
    if (x2 - x1 < 1 || y2 - y1 < 1) continue;
    auto& [boxes, scores] = by_class[best];
    boxes.push_back(Box::from_corners(x1, y1, x2, y2));
    scores.push_back(score);
  }
  std::vector<Detection> out;
  for (auto& [cls, bs] : by_class)
    for (int i : non_maximum_suppression(bs.first, bs.second, options.nms_iou)) {
      Detection d;
      d.frame = frame;
      d.box = bs.first[i];
      d.score = bs.second[i];
      d.class_id = cls;
      out.push_back(d);
    }
  std::sort(out.begin(), out.end(), [](const Detection& x, const Detection& y) { return x.score > y.score; });
  return out;
}

struct Detector::Impl {
  cv::dnn::Net net;

  cv::Mat forward(const cv::Mat& square, YoloLayout layout) {
    // YOLOX takes BGR 0..255; the YOLOv5/v8 exports RGB in [0, 1]. NCHW both.
    const bool yolox = layout == YoloLayout::Yolox;
    const cv::Mat blob = cv::dnn::blobFromImage(square, yolox ? 1.0 : 1.0 / 255.0, cv::Size(), cv::Scalar(),
                                                /*swapRB=*/!yolox, false);
    net.setInput(blob);
    cv::Mat out = net.forward();
    if (out.dims == 2) out = out.reshape(1, {1, out.rows, out.cols});
    return out;
  }
};

Detector::Detector(DetectorOptions options) : options_(std::move(options)), impl_(std::make_unique<Impl>()) {
  const std::string file = options_.model.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(options_.model, ec)) throw InputError(file, "no such ONNX model file");
  try {
    impl_->net = cv::dnn::readNetFromONNX(file);
  } catch (const cv::Exception& e) {
    throw InputError(file, std::string("cannot load the ONNX model: ") + e.what());
  }
  if (impl_->net.empty()) throw InputError(file, "cannot load the ONNX model");
  if (options_.input_size < 0) throw InputError(file, "the input size must be positive");
  // Resolve the layout and input size once, on a grey square (the output's shape does not depend
  // on the pixels): YOLOX at its 416 first when nothing is said, else 640.
  auto probe = [&](int size) {
    try {
      return detect_yolo_layout(impl_->forward(cv::Mat(size, size, CV_8UC3, cv::Scalar(114, 114, 114)), options_.layout),
                                size, options_.num_classes);
    } catch (const std::exception& e) {
      throw InputError(file, "the model does not run on a " + std::to_string(size) + " x " + std::to_string(size) +
                                 " input, or gives no YOLO output: " + e.what());
    }
  };
  if (options_.input_size == 0) {
    if (options_.layout == YoloLayout::Yolox) options_.input_size = 416;
    else if (options_.layout != YoloLayout::Auto) options_.input_size = 640;
    else if (probe(416) == YoloLayout::Yolox) options_.input_size = 416, options_.layout = YoloLayout::Yolox;
    else options_.input_size = 640;
  }
  if (options_.layout == YoloLayout::Auto) options_.layout = probe(options_.input_size);
}
Detector::~Detector() = default;
Detector::Detector(Detector&&) noexcept = default;
Detector& Detector::operator=(Detector&&) noexcept = default;

std::vector<Detection> Detector::detect(const cv::Mat& image, int frame) {
  const bool yolox = options_.layout == YoloLayout::Yolox;
  Letterbox lb;
  const cv::Mat input = letterbox(image, options_.input_size, lb, yolox, options_.rect);
  return decode_yolo(impl_->forward(input, options_.layout), lb, options_, frame, image.cols, image.rows);
}

std::filesystem::path resolve_detector_model(const std::filesystem::path& model, const std::string& option) {
  if (!model.empty()) return model;
  const std::filesystem::path fallback = default_detector_model();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(fallback, ec))
    throw InputError(option, "no detector given, and the default YOLOX-Nano model " + fallback.string() +
                                 " is absent: give " + option + " PATH.onnx (a YOLOX, YOLOv5 or YOLOv8 ONNX export)");
  return fallback;
}

std::vector<Detection> detect_frames(Detector& detector, FrameSource& frames, Progress* progress) {
  std::vector<Detection> out;
  for (int i = 0; i < frames.size(); ++i) {
    throw_if_stop_requested("");
    const auto d = detector.detect(frames.read(i), frames.numbers()[std::size_t(i)]);
    out.insert(out.end(), d.begin(), d.end());
    if (progress) progress->advance(1, std::to_string(d.size()) + " vehicles");
  }
  return out;
}

}  // namespace fvl::perception

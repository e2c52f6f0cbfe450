#include "fvl/perception/detector.hpp"

#include <algorithm>
#include <map>
#include <numeric>
#include <stdexcept>

#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

#include "fvl/core/error.hpp"

namespace fvl::perception {

Letterbox letterbox_for(int width, int height, int size) {
  Letterbox lb;
  lb.scale = std::min(double(size) / width, double(size) / height);
  lb.pad_x = 0.5 * (size - width * lb.scale);
  lb.pad_y = 0.5 * (size - height * lb.scale);
  return lb;
}

cv::Mat letterbox(const cv::Mat& image, int size, Letterbox& lb) {
  lb = letterbox_for(image.cols, image.rows, size);
  cv::Mat bgr = image;
  if (image.channels() == 1) cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  cv::Mat out(size, size, CV_8UC3, cv::Scalar(114, 114, 114));
  // Resize to the exact scaled size and place it at the (rounded) padding; the mapping uses the
  // same scale and padding, so a box maps back to within half a pixel.
  const int w = std::max(1, static_cast<int>(std::lround(image.cols * lb.scale)));
  const int h = std::max(1, static_cast<int>(std::lround(image.rows * lb.scale)));
  const int x0 = static_cast<int>(std::lround(lb.pad_x - 0.01)), y0 = static_cast<int>(std::lround(lb.pad_y - 0.01));
  cv::Mat resized;
  cv::resize(bgr, resized, {w, h}, 0, 0, cv::INTER_LINEAR);
  resized.copyTo(out(cv::Rect(x0, y0, std::min(w, size - x0), std::min(h, size - y0))));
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
  if (output.depth() != CV_32F || output.dims != 3 || output.size[0] != 1)
    throw std::invalid_argument("decode_yolo: expected a float (1, rows, columns) tensor");
  const int a = output.size[1], b = output.size[2], K = options.num_classes;
  bool v5;
  if (b == 5 + K) v5 = true;
  else if (a == 4 + K) v5 = false;
  else if (b == 4 + K) v5 = false;
  else
    throw std::invalid_argument("decode_yolo: output (1, " + std::to_string(a) + ", " + std::to_string(b) +
                                ") is neither (1, N, 5 + K) nor (1, 4 + K, N) for K = " + std::to_string(K));
  const bool transposed = !v5 && a == 4 + K && b != 4 + K;
  const int n = transposed ? b : a;
  const float* data = output.ptr<float>();
  auto at = [&](int row, int col) { return transposed ? data[col * b + row] : data[row * b + col]; };

  std::map<int, std::pair<std::vector<Box>, std::vector<double>>> by_class;
  for (int i = 0; i < n; ++i) {
    const int first_class = v5 ? 5 : 4;
    int best = 0;
    float best_score = at(i, first_class);
    for (int k = 1; k < K; ++k)
      if (at(i, first_class + k) > best_score) {
        best_score = at(i, first_class + k);
        best = k;
      }
    const double score = v5 ? double(best_score) * at(i, 4) : best_score;
    if (score < options.score_threshold) continue;
    if (!options.classes.empty() && std::find(options.classes.begin(), options.classes.end(), best) == options.classes.end())
      continue;
    Box box = lb.to_image({at(i, 0), at(i, 1), at(i, 2), at(i, 3)});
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
};

Detector::Detector(DetectorOptions options) : options_(std::move(options)), impl_(std::make_unique<Impl>()) {
  try {
    impl_->net = cv::dnn::readNetFromONNX(options_.model.string());
  } catch (const cv::Exception& e) {
    throw InputError(options_.model.string(), std::string("cannot load the ONNX model: ") + e.what());
  }
  if (impl_->net.empty()) throw InputError(options_.model.string(), "cannot load the ONNX model");
}
Detector::~Detector() = default;
Detector::Detector(Detector&&) noexcept = default;
Detector& Detector::operator=(Detector&&) noexcept = default;

std::vector<Detection> Detector::detect(const cv::Mat& image, int frame) {
  Letterbox lb;
  const cv::Mat input = letterbox(image, options_.input_size, lb);
  // YOLO exports take RGB in [0, 1], NCHW.
  const cv::Mat blob = cv::dnn::blobFromImage(input, 1.0 / 255.0, cv::Size(), cv::Scalar(), /*swapRB=*/true, false);
  impl_->net.setInput(blob);
  cv::Mat out = impl_->net.forward();
  if (out.dims == 2) out = out.reshape(1, {1, out.rows, out.cols});
  return decode_yolo(out, lb, options_, frame, image.cols, image.rows);
}

}  // namespace fvl::perception

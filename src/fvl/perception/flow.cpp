#include "fvl/perception/flow.hpp"

#include <cmath>
#include <cstdlib>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/optflow.hpp>
#include <opencv2/video/tracking.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/core/text.hpp"

namespace fvl::perception {

FlowMethod parse_flow_method(const std::string& name, const std::string& where) {
  if (name == "dis") return FlowMethod::Dis;
  if (name == "farneback") return FlowMethod::Farneback;
  if (name == "tvl1") return FlowMethod::TvL1;
  throw InputError(where, "unknown flow method '" + name + "' (dis, farneback, tvl1)");
}

const char* to_string(FlowMethod m) {
  switch (m) {
    case FlowMethod::Dis: return "dis";
    case FlowMethod::Farneback: return "farneback";
    case FlowMethod::TvL1: return "tvl1";
  }
  return "?";
}

struct FlowEstimator::Impl {
  cv::Ptr<cv::DenseOpticalFlow> engine;
};

FlowOptions parse_flow_spec(const std::string& spec, const std::string& default_preset, const std::string& where) {
  FlowOptions f;
  std::string name = spec;
  if (const auto at = spec.find('@'); at != std::string::npos) {
    name = spec.substr(0, at);
    const std::string scale = spec.substr(at + 1);
    const auto value = to_number(scale);
    if (!value || !(*value > 0 && *value <= 1))
      throw InputError(where, fmt::format("'{}': the scale after @ must be in (0, 1]", spec));
    f.scale = *value;
  }
  f.dis_preset = default_preset;
  if (name.rfind("dis-", 0) == 0) {
    f.dis_preset = name.substr(4);
    name = "dis";
    if (f.dis_preset != "ultrafast" && f.dis_preset != "fast" && f.dis_preset != "medium")
      throw InputError(where, fmt::format("'{}': unknown DIS preset (ultrafast, fast, medium)", spec));
  }
  f.method = parse_flow_method(name, where);
  return f;
}

std::string flow_spec(const FlowOptions& f) {
  const std::string name = f.method == FlowMethod::Dis ? "dis-" + f.dis_preset : to_string(f.method);
  return f.scale == 1.0 ? name : fmt::format("{}@{:g}", name, f.scale);
}

FlowEstimator::FlowEstimator(FlowOptions options) : options_(std::move(options)), impl_(std::make_unique<Impl>()) {
  if (!(options_.scale > 0 && options_.scale <= 1))
    throw InputError(setting("flow_scale"), "must be in (0, 1], got " + std::to_string(options_.scale));
  switch (options_.method) {
    case FlowMethod::Dis: {
      int preset;
      if (options_.dis_preset == "ultrafast") preset = cv::DISOpticalFlow::PRESET_ULTRAFAST;
      else if (options_.dis_preset == "fast") preset = cv::DISOpticalFlow::PRESET_FAST;
      else if (options_.dis_preset == "medium") preset = cv::DISOpticalFlow::PRESET_MEDIUM;
      else throw InputError(setting("dis_preset"), "unknown preset '" + options_.dis_preset + "' (ultrafast, fast, medium)");
      impl_->engine = cv::DISOpticalFlow::create(preset);
      break;
    }
    case FlowMethod::Farneback:
      // OpenCV's sample parameters for driving scenes: 5 levels for the large motions near the
      // camera, a 15 px window.
      impl_->engine = cv::FarnebackOpticalFlow::create(5, 0.5, false, 15, 3, 5, 1.2, 0);
      break;
    case FlowMethod::TvL1:
      impl_->engine = cv::optflow::DualTVL1OpticalFlow::create();
      break;
  }
}
FlowEstimator::~FlowEstimator() = default;
FlowEstimator::FlowEstimator(FlowEstimator&&) noexcept = default;
FlowEstimator& FlowEstimator::operator=(FlowEstimator&&) noexcept = default;

cv::Mat to_gray8(const cv::Mat& image) {
  cv::Mat m = image;
  if (m.depth() == CV_16U) m.convertTo(m, CV_8U, 1.0 / 257.0);
  else if (m.depth() != CV_8U) m.convertTo(m, CV_8U);
  if (m.channels() == 3) cv::cvtColor(m, m, cv::COLOR_BGR2GRAY);
  else if (m.channels() == 4) cv::cvtColor(m, m, cv::COLOR_BGRA2GRAY);
  return m;
}

cv::Mat FlowEstimator::flow(const cv::Mat& from, const cv::Mat& to) {
  if (from.empty() || from.size() != to.size())
    throw std::invalid_argument("FlowEstimator: images empty or of different sizes");
  cv::Mat a = to_gray8(from), b = to_gray8(to);
  if (options_.scale != 1.0) {
    cv::resize(a, a, cv::Size(), options_.scale, options_.scale, cv::INTER_AREA);
    cv::resize(b, b, cv::Size(), options_.scale, options_.scale, cv::INTER_AREA);
  }
  cv::Mat f;
  impl_->engine->calc(a, b, f);
  if (f.type() != CV_32FC2) f.convertTo(f, CV_32FC2);
  if (options_.scale != 1.0) {
    cv::resize(f, f, from.size(), 0, 0, cv::INTER_LINEAR);
    // Displacements grow with the grid: scale x and y by their own ratios of sizes.
    const double sx = double(from.cols) / a.cols, sy = double(from.rows) / a.rows;
    f = f.mul(cv::Scalar(sx, sy));
  }
  return f;
}

cv::Mat FlowEstimator::causal_flow(const cv::Mat& previous, const cv::Mat& current) {
  cv::Mat f = flow(current, previous);
  f *= -1.0;
  return f;
}

double mean_end_point_error(const cv::Mat& estimate, const cv::Mat& truth) {
  if (estimate.type() != CV_32FC2 || truth.type() != CV_32FC2 || estimate.size() != truth.size())
    throw std::invalid_argument("mean_end_point_error: expected two CV_32FC2 maps of one size");
  double sum = 0;
  long n = 0;
  for (int y = 0; y < truth.rows; ++y) {
    const cv::Vec2f* e = estimate.ptr<cv::Vec2f>(y);
    const cv::Vec2f* t = truth.ptr<cv::Vec2f>(y);
    for (int x = 0; x < truth.cols; ++x) {
      if (!std::isfinite(t[x][0]) || !std::isfinite(t[x][1]) || std::abs(t[x][0]) > 1e9f || std::abs(t[x][1]) > 1e9f)
        continue;
      sum += std::hypot(double(e[x][0]) - t[x][0], double(e[x][1]) - t[x][1]);
      ++n;
    }
  }
  return n > 0 ? sum / n : 0.0;
}

}  // namespace fvl::perception

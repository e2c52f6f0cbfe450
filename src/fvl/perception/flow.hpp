#pragma once
// Dense optical flow between consecutive frames (OpenCV: DIS, Farneback, TV-L1); flow computed
// elsewhere (FlowNet2, RAFT) comes as Middlebury .flo files (data/flo.hpp).
//
// Which flow feeds O_t: data/track.hpp defines it (the motion from frame t-1 to frame t on frame t's
// grid, so O_t is known as soon as frame t arrives); causal_flow() computes that map from two
// frames, and the simulator's true field (sim/motion_field.hpp) is the same quantity, so features
// extracted from video and the simulator's true features mean the same thing. The simulator's
// motion/000005.flo is the true map of frame 5 (the motion 4 -> 5 on frame 5); a folder of
// precomputed flow (`fvl extract` reads <frame stem>.flo) holds the same maps, e.g.
// -FlowNet2(frame t, frame t-1).

#include <filesystem>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "fvl/core/setting.hpp"

namespace fvl::perception {

enum class FlowMethod { Dis, Farneback, TvL1 };
/// "dis", "farneback", "tvl1"; throws InputError naming `where` otherwise.
FlowMethod parse_flow_method(const std::string& name, const std::string& where = setting("flow"));
const char* to_string(FlowMethod m);

struct FlowOptions {
  FlowMethod method = FlowMethod::Dis;
  /// DIS preset: "ultrafast", "fast" or "medium" (OpenCV's presets; medium is the most accurate).
  std::string dis_preset = "medium";
  /// Images are resized by this factor before the flow is computed and the flow is brought back
  /// to full size (values and grid), trading accuracy for speed; 1 = full resolution.
  double scale = 1.0;
};

/// "dis", "dis-fast", "tvl1", "dis-medium@0.5": a method, DIS's preset (default `default_preset`)
/// and the image scale the flow is computed at; InputError naming `where` otherwise.
FlowOptions parse_flow_spec(const std::string& spec, const std::string& default_preset = "medium",
                            const std::string& where = setting("flow"));
/// The spec back: "dis-medium", "dis-fast@0.5", "farneback".
std::string flow_spec(const FlowOptions& f);

/// Computes dense flow. One instance per thread (OpenCV's estimators keep state).
class FlowEstimator {
 public:
  explicit FlowEstimator(FlowOptions options = {});
  ~FlowEstimator();
  FlowEstimator(FlowEstimator&&) noexcept;
  FlowEstimator& operator=(FlowEstimator&&) noexcept;

  /// Flow from `from` to `to` (8-bit, grey or BGR, same size): a CV_32FC2 map with
  /// to(y + v, x + u) ~ from(y, x) at each pixel (x, y) of `from`.
  cv::Mat flow(const cv::Mat& from, const cv::Mat& to);
  /// The map O_t is pooled from (data/track.hpp): the motion from `previous` (frame t-1) to
  /// `current` (frame t) on current's pixel grid, i.e. -flow(current, previous). Each pixel p of
  /// `current` gets p - q, q where `previous` showed the same point. Uses no other frame.
  cv::Mat causal_flow(const cv::Mat& previous, const cv::Mat& current);
  const FlowOptions& options() const { return options_; }

 private:
  struct Impl;
  FlowOptions options_;
  std::unique_ptr<Impl> impl_;
};

/// 8-bit grey version of an image (BGR, BGRA, grey; 16-bit is scaled down).
cv::Mat to_gray8(const cv::Mat& image);

/// End-point error: the mean over pixels of |estimate - truth| (both CV_32FC2, same size),
/// skipping pixels where the truth is unknown (non-finite or above 1e9).
double mean_end_point_error(const cv::Mat& estimate, const cv::Mat& truth);

}  // namespace fvl::perception

#pragma once
// How close the extracted features come to the truth, on videos that have it (the simulator's
// OUT/videos/<video>/{motion/*.flo, gt.txt, ego_poses.txt}):
// - dense flow: the end-point error (EPE) against the true motion field over all pixels and over
//   the vehicles' pixels (the true boxes), KITTI's outlier rate Fl (EPE > 3 px and > 5% of the
//   true motion), and the error of O_t itself: both fields ROI-pooled at the true boxes
//   (roi_pool.hpp), the end-point error of each of the 25 cells;
// - ego-motion: the estimated against the true poses, per frame step (the relative motion
//   R_t^{t+1}, T_t^{t+1}) and at the paper's horizon (E_{t0+delta}, the planned ego-motion feature
//   over delta frames, geometry/ego_motion.hpp), yaw in degrees and position in metres.

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/geometry/box.hpp"
#include "fvl/geometry/ego_motion.hpp"
#include "fvl/geometry/roi_grid.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/visual_odometry.hpp"

namespace fvl {
class Progress;
}

namespace fvl::perception {

/// Flow errors summed over frame pairs; the figures are the means.
struct FlowErrorStats {
  long frames = 0;
  long pixels = 0, box_pixels = 0, outliers = 0;  ///< known true pixels; those in a true box; Fl outliers
  double epe_sum = 0, box_epe_sum = 0;
  long cells = 0;              ///< O_t cells compared (25 per true box)
  double cell_epe_sum = 0;     ///< |O_t estimated - O_t true| per cell, pixels per frame
  double cell_truth_sum = 0;   ///< |O_t true| per cell, for scale
  double seconds = 0;          ///< time spent computing the estimates (set by the caller)

  double epe() const { return pixels > 0 ? epe_sum / pixels : 0.0; }
  double box_epe() const { return box_pixels > 0 ? box_epe_sum / box_pixels : 0.0; }
  double fl() const { return pixels > 0 ? double(outliers) / pixels : 0.0; }
  double feature_epe() const { return cells > 0 ? cell_epe_sum / cells : 0.0; }
  double feature_magnitude() const { return cells > 0 ? cell_truth_sum / cells : 0.0; }
  double fps() const { return seconds > 0 ? frames / seconds : 0.0; }
  FlowErrorStats& operator+=(const FlowErrorStats& o);
};

/// Adds one pair's errors: `estimate` and `truth` are CV_32FC2 fields of one size (truth pixels
/// non-finite or above 1e9 are unknown and skipped), `boxes` the true boxes of the pair's first
/// frame. Throws std::invalid_argument on maps of other types or sizes.
void accumulate_flow_error(const cv::Mat& estimate, const cv::Mat& truth, const std::vector<Box>& boxes,
                           const RoiGridSpec& roi, FlowErrorStats& stats);

/// Ego-motion errors summed over steps and windows.
struct EgoErrorStats {
  long steps = 0;
  double step_yaw_sum = 0;    ///< |yaw error| of R_t^{t+1}, radians
  double step_trans_sum = 0;  ///< |T error| of T_t^{t+1}, metres
  double path_m = 0;          ///< true distance travelled, sum of |T_t^{t+1}|
  int horizon = 10;
  long windows = 0;
  double horizon_yaw_sum = 0, horizon_pos_sum = 0;  ///< |yaw| and |(x, z)| error of E_{t0+horizon}
  double horizon_true_dist_sum = 0;                 ///< |(x, z)| of the true E_{t0+horizon}, for scale
  /// Drift over the whole video: the position error of the last pose (both trajectories from the
  /// first pose), summed over videos, against path_m.
  double end_pos_sum = 0;
  /// KITTI's odometry metric on the ground plane: every sub-sequence of 100, 200, ..., 800 m of
  /// true path (first frames every 10), the relative position error over its length.
  long segments = 0;
  double segment_err_sum = 0;

  double step_yaw_deg() const;
  double step_trans_m() const { return steps > 0 ? step_trans_sum / steps : 0.0; }
  double horizon_yaw_deg() const;
  double horizon_pos_m() const { return windows > 0 ? horizon_pos_sum / windows : 0.0; }
  /// Position error at the horizon over the true distance covered there (0 when at rest).
  double horizon_pos_relative() const { return horizon_true_dist_sum > 0 ? horizon_pos_sum / horizon_true_dist_sum : 0.0; }
  /// Position error at the end of the video over the path length (summed over videos).
  double drift_relative() const { return path_m > 0 ? end_pos_sum / path_m : 0.0; }
  /// KITTI's translational error (a fraction; 0 when no video is 100 m long).
  double kitti_translation_error() const { return segments > 0 ? segment_err_sum / segments : 0.0; }
  EgoErrorStats& operator+=(const EgoErrorStats& o);
};

/// Compares estimated and true poses of the same frames, each in its own fixed world frame (so
/// only relative motions are compared): every step t -> t+1, and E_{t0+horizon} for every t0 with
/// t0 + horizon in range. Throws std::invalid_argument when the sizes differ or horizon < 1.
EgoErrorStats compare_ego_motion(const std::vector<Pose2>& estimate, const std::vector<Pose2>& truth, int horizon = 10);

// ---------------------------------------------------------------------------------------------
// One video with its truth, laid out as the simulator writes it (sim/simulator.hpp):
// <dir>/frames/000001.png ..., gt.txt (MOT), ego_poses.txt ("frame yaw x z"), camera.json,
// motion/000002.flo ... (the true map of frame 2, the motion 1 -> 2 on frame 2, ...),
// odometry.txt (optional). Or a real sequence with true poses but no true motion field, as KITTI
// odometry lays it out: image_0/ (or frames/), poses.txt (12-number lines) or ego_poses.txt,
// calib.txt (or camera.json); its flow is then not measured, only the ego-motion. Flow is measured as O_t uses it: FlowEstimator::causal_flow(t-1, t)
// against motion/<t>.flo, pooled at frame t's true boxes.

struct AccuracyOptions {
  std::vector<FlowOptions> flows{FlowOptions{}};  ///< each method is measured on the same pairs
  bool vo = true;
  /// VO methods measured side by side (parse_vo_method); the first is also run with the
  /// odometry's step lengths when the video has odometry.txt. Camera height and pitch come from
  /// camera.json (or calib.txt).
  std::vector<VoOptions> vo_methods{VoOptions{}};
  int horizon = 10;      ///< delta, frames (the paper's 1 s at 10 fps)
  int max_frames = 0;    ///< the first frames only (0 = all)
  RoiGridSpec roi;
};

struct VideoAccuracy {
  std::string name;
  int frames = 0, width = 0, height = 0;
  bool has_flow = false;            ///< the video has a true motion field (motion/*.flo)
  std::vector<FlowErrorStats> flow;  ///< one per AccuracyOptions::flows (with has_flow)
  bool has_vo = false, has_odometry = false;
  struct VoMethod {
    std::string name;           ///< vo_method_name
    EgoErrorStats errors;
    double seconds = 0;
    int held_frames = 0;
  };
  std::vector<VoMethod> vo_methods;  ///< one per AccuracyOptions::vo_methods
  EgoErrorStats vo;             ///< the first VO method, with its road-plane scale
  EgoErrorStats vo_odometry;    ///< VO with the step lengths of odometry.txt (rotation and direction only)
  EgoErrorStats odometry;       ///< odometry.txt through read_ego_poses (the pose conversion)
  double vo_seconds = 0;        ///< the first VO method's time, all frames
  int vo_held_frames = 0;
};

/// Measures the flow methods and VO of `options` on the video in `dir` (the flow only when it has
/// motion/). Throws InputError naming the file at fault (a missing gt.txt beside motion/, a missing
/// ego_poses.txt/poses.txt or motion/ file, a size mismatch).
VideoAccuracy evaluate_video_accuracy(const std::filesystem::path& dir, const AccuracyOptions& options,
                                      Progress* progress = nullptr);

}  // namespace fvl::perception

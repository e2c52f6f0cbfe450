#pragma once
// Monocular visual odometry for the ego-motion cue when the video comes without odometry: point
// matches between consecutive frames, the essential matrix by RANSAC, the relative pose recovered
// (rotation and the direction of translation), and the metric scale from the camera's known
// height above the road. The matches come from
// - KLT (the default): Shi-Tomasi corners tracked by pyramidal Lucas-Kanade, forward and
//   backward (a match whose backward track misses its start by more than a pixel is dropped),
//   each start guessed from the last step's road-plane homography so fast road motion at the
//   bottom of the image stays inside the pyramid's reach; about 4x cheaper than ORB;
// - ORB features with Lowe's ratio test, refined to sub-pixel by Lucas-Kanade;
// - the dense flow already computed for O_t (the pipeline's causal map of each frame, the motion
//   t-1 -> t on frame t: data/track.hpp): the reference frame's corners are carried from frame to
//   frame through the maps, which costs no image pyramid and no Lucas-Kanade of its own.
// The scale comes from
// - the road plane (the default): road-region inliers triangulated with the unit baseline, a
//   plane fitted to them by RANSAC (normal within 12 degrees of the mount's), the road normal
//   pooled over the last frames and drawn towards the mount's (so the slope and the car's
//   pitching are followed, not only a fixed mount pitch), the plane's distance with that normal
//   giving the step length h / d, and
//   the step lengths of the last frames fitted by a robust line (a trend, causal: frames up to t
//   only), so one bad pair does not jump the speed;
// - the road homography of one pair with the mount's fixed normal (the first version): matches in
//   the road region must follow R + s t n^T / h, which fixes the step length s, the largest
//   group of consistent values, the median of the last three.
// A step length from odometry (CAN speed) replaces either when given.
//
// Robustness: a frame with too few features or matches (a dark tunnel, a blurred frame, a white
// wall) does not break the trajectory: its motion is held (the last good step repeated, the
// constant-velocity guess), the last good frame is kept as the reference, and the next frame with
// enough matches is registered against it, which recovers the pose. A car at rest gives a zero
// step rather than a random translation direction: the background flow (the road region's
// matches, which move most under any translation) barely moves, whatever the other cars do.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/core/setting.hpp"
#include "fvl/geometry/camera.hpp"
#include "fvl/perception/odometry.hpp"

namespace fvl::perception {

enum class VoTracker { Klt, Orb, Flow };
enum class VoScale { RoadPlane, PairHomography };

struct VoOptions {
  VoTracker tracker = VoTracker::Klt;
  VoScale scale = VoScale::RoadPlane;
  int features = 3000;              ///< ORB features per frame
  double ratio = 0.8;               ///< Lowe's ratio test on the two best Hamming matches
  int corners = 1500;               ///< KLT: corners per frame
  double ransac_threshold_px = 1.0; ///< essential-matrix RANSAC inlier distance
  int min_inliers = 25;             ///< fewer and the frame is held
  double still_px = 0.4;            ///< median background (road-region) displacement below this: at rest
  int max_hold = 10;                ///< frames held before the reference is given up
  double camera_height_m = kDefaultCameraHeightM;
  double pitch_rad = 0;             ///< camera mount pitch, looking down
  /// Frames over which the road plane's normal and the step lengths are pooled (RoadPlane).
  int scale_window = 5;
  /// The mount's normal's share in the road normal the step length is measured with (RoadPlane;
  /// 0: the fitted planes' alone, 1: the mount's alone). 0.3 measured best on the simulator and
  /// on KITTI 01 (docs/RESULTS.md, visual odometry).
  double normal_prior = 0.3;
  /// Step length (m per frame) before any scale was measured: 1 m/frame = 36 km/h at 10 fps.
  double initial_step_m = 1.0;
};

/// "klt-plane" (the default), "klt-homography", "orb-plane", "orb-homography" (the first
/// version), "flow-plane", "flow-homography": the tracker and the scale of `base`. InputError
/// naming `where` otherwise.
VoOptions parse_vo_method(const std::string& name, VoOptions base = {}, const std::string& where = setting("vo"));
/// The name parse_vo_method takes for these options.
std::string vo_method_name(const VoOptions& options);

/// The relative motion of a camera between two frames, in the first camera's frame:
/// p_first = R p_second + t (so t is the second camera's centre).
struct RelativeMotion {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  ///< unit direction from the essential matrix, then scaled
  int inliers = 0;
  bool ok = false;                  ///< the essential matrix gave a pose
  bool still = false;               ///< the car was judged at rest
  std::optional<double> ground_scale;  ///< the step length in metres from the road plane, when found
  /// RoadPlane: the road plane fitted to the triangulated road points, n . X = d in the first
  /// camera's frame with the unit baseline (n the downward normal, unit), when found.
  std::optional<Eigen::Vector4d> road_plane;
  int road_points = 0;              ///< road-plane inliers
};

/// The core on matched points (same order; pixel-index coordinates as OpenCV's detectors give
/// them, pixel centres at integers): essential matrix, pose, ground plane. With RoadPlane the
/// step length is measured with `road_normal` (the pooled downward normal in the first camera's
/// frame; none: the mount's), and the plane fitted freely is returned for the pooling.
RelativeMotion estimate_relative_motion(const std::vector<cv::Point2f>& first, const std::vector<cv::Point2f>& second,
                                        const PinholeCamera& camera, const VoOptions& options,
                                        const std::optional<Eigen::Vector3d>& road_normal = std::nullopt);

/// What happened at one frame, for the log and the tests.
struct VoFrameStatus {
  enum Kind { First, Tracked, Still, Held } kind = First;
  int matches = 0, inliers = 0;
  bool scale_from_ground = false;
  int road_points = 0;   ///< road-plane inliers (RoadPlane)
};

// The steps of VisualOdometry::add_frame, each on its own (and tested so).

/// Point matches between a reference frame and the current one (same order).
struct VoMatches {
  std::vector<cv::Point2f> reference, current;
};

/// Where the last step, repeated `gap` times (the camera's rotation R and centre C after them, in
/// the reference camera's frame), takes each corner of the reference frame: through the road
/// plane (normal `road_normal` in the camera's frame, the camera `height` above it) below the
/// horizon, through the rotation alone above it and beyond 80 m; a corner whose guess leaves the
/// image keeps its position. Lucas-Kanade starts there, so fast road motion stays in its reach.
std::vector<cv::Point2f> predict_corner_positions(const std::vector<cv::Point2f>& corners, const PinholeCamera& camera,
                                                  const Eigen::Matrix3d& R, const Eigen::Vector3d& C,
                                                  const Eigen::Vector3d& road_normal, double height, cv::Size image);

/// Pyramidal Lucas-Kanade from the reference corners (starting at `guess`) and back; a match is
/// kept when both directions succeed, the backward track ends within a pixel of its start and the
/// forward one inside the image.
VoMatches match_klt(const std::vector<cv::Mat>& reference_pyramid, const std::vector<cv::Mat>& pyramid,
                    const std::vector<cv::Point2f>& corners, const std::vector<cv::Point2f>& guess, cv::Size image);

/// Carries points of frame t-1 to frame t through frame t's causal map (the motion t-1 -> t on
/// frame t's grid, CV_32FC2): the p with p - flow(p) = q, by three fixed-point steps from
/// q + flow(q). A point that leaves the image, or whose map is unknown there, is no longer alive.
void advance_by_flow(std::vector<cv::Point2f>& points, std::vector<unsigned char>& alive, const cv::Mat& causal_flow);

/// The car's speed (metres per frame) at frame `index` from the recent per-frame measurements
/// (frame, speed): those within 20% of their median, fitted by a line evaluated at `index` (no
/// lag when the car speeds up or brakes), the mean or the median with too few for a line, and
/// kept within 10% of the measurements' range.
double fit_speed_trend(const std::vector<std::pair<int, double>>& window, int index);

class VisualOdometry {
 public:
  VisualOdometry(const PinholeCamera& camera, VoOptions options = {});
  ~VisualOdometry();
  VisualOdometry(VisualOdometry&&) noexcept;
  VisualOdometry& operator=(VisualOdometry&&) noexcept;

  /// Adds the next frame (8-bit grey or BGR); `step_length_m`, when known from odometry, is the
  /// distance travelled since the previous frame. The Flow tracker reads `causal_flow`, the frame's
  /// map of the motion from the previous frame (CV_32FC2, the image's size); without one it
  /// computes it (DIS medium). Returns the camera pose in the first camera's frame.
  const CameraPose& add_frame(const cv::Mat& image, std::optional<double> step_length_m = std::nullopt,
                              const cv::Mat* causal_flow = nullptr);

  const std::vector<CameraPose>& poses() const { return poses_; }
  const std::vector<VoFrameStatus>& status() const { return status_; }
  const VoOptions& options() const { return options_; }
  /// The poses on the ground plane (the paper's frame), first pose (0, 0, 0).
  std::vector<Pose2> ground_poses() const;

 private:
  struct Impl;
  PinholeCamera camera_;
  VoOptions options_;
  std::unique_ptr<Impl> impl_;
  std::vector<CameraPose> poses_;
  std::vector<VoFrameStatus> status_;

  // add_frame's steps.
  VoMatches match(const cv::Mat& gray, const std::vector<cv::Mat>& pyramid, const std::vector<cv::KeyPoint>& keys,
                  const cv::Mat& desc, int gap);
  void make_reference(const cv::Mat& gray, std::vector<cv::Mat>& pyramid, std::vector<cv::KeyPoint>& keys,
                      const cv::Mat& desc, int index);
  double step_length(const RelativeMotion& m, int index, int gap, VoFrameStatus& st);
};

}  // namespace fvl::perception

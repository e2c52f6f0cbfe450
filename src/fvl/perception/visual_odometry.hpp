#pragma once
// Monocular visual odometry for the ego-motion cue when the video comes without odometry: ORB
// features matched between consecutive frames, the essential matrix by RANSAC, the relative pose
// recovered (rotation and the direction of translation), and the metric scale from the camera's
// known height above the road: matches in the road region (below the horizon, the middle of the
// image) must follow the road plane's homography R + s t n^T / h, which fixes the step length s;
// the road is the largest group of consistent values. A step length from odometry (CAN speed)
// replaces it when given.
//
// Robustness: a frame with too few features or matches (a dark tunnel, a blurred frame, a white
// wall) does not break the trajectory: its motion is held (the last good step repeated, the
// constant-velocity guess), the last good frame is kept as the reference, and the next frame with
// enough matches is registered against it, which recovers the pose. A car at rest (matches that
// barely move) gives a zero step rather than a random translation direction.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/geometry/camera.hpp"
#include "fvl/perception/odometry.hpp"

namespace fvl::perception {

struct VoOptions {
  int features = 3000;              ///< ORB features per frame
  double ratio = 0.8;               ///< Lowe's ratio test on the two best Hamming matches
  double ransac_threshold_px = 1.0; ///< essential-matrix RANSAC inlier distance
  int min_inliers = 25;             ///< fewer and the frame is held
  double still_px = 0.4;            ///< median match displacement below this: the car is at rest
  int max_hold = 10;                ///< frames held before the reference is given up
  double camera_height_m = kDefaultCameraHeightM;
  double pitch_rad = 0;             ///< camera mount pitch, looking down
  /// Step length (m per frame) before any scale was measured: 1 m/frame = 36 km/h at 10 fps.
  double initial_step_m = 1.0;
};

/// The relative motion of a camera between two frames, in the first camera's frame:
/// p_first = R p_second + t (so t is the second camera's centre).
struct RelativeMotion {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  ///< unit direction from the essential matrix, then scaled
  int inliers = 0;
  bool ok = false;                  ///< the essential matrix gave a pose
  bool still = false;               ///< the car was judged at rest
  std::optional<double> ground_scale;  ///< the step length in metres from the road plane, when found
};

/// The core on matched points (same order; pixel-index coordinates as OpenCV's detectors give
/// them, pixel centres at integers): essential matrix, pose, ground plane.
RelativeMotion estimate_relative_motion(const std::vector<cv::Point2f>& first, const std::vector<cv::Point2f>& second,
                                        const PinholeCamera& camera, const VoOptions& options);

/// What happened at one frame, for the log and the tests.
struct VoFrameStatus {
  enum Kind { First, Tracked, Still, Held } kind = First;
  int matches = 0, inliers = 0;
  bool scale_from_ground = false;
};

class VisualOdometry {
 public:
  VisualOdometry(const PinholeCamera& camera, VoOptions options = {});
  ~VisualOdometry();
  VisualOdometry(VisualOdometry&&) noexcept;
  VisualOdometry& operator=(VisualOdometry&&) noexcept;

  /// Adds the next frame (8-bit grey or BGR); `step_length_m`, when known from odometry, is the
  /// distance travelled since the previous frame. Returns the camera pose in the first camera's
  /// frame.
  const CameraPose& add_frame(const cv::Mat& image, std::optional<double> step_length_m = std::nullopt);

  const std::vector<CameraPose>& poses() const { return poses_; }
  const std::vector<VoFrameStatus>& status() const { return status_; }
  /// The poses on the ground plane (the paper's frame), first pose (0, 0, 0).
  std::vector<Pose2> ground_poses() const;

 private:
  struct Impl;
  PinholeCamera camera_;
  VoOptions options_;
  std::unique_ptr<Impl> impl_;
  std::vector<CameraPose> poses_;
  std::vector<VoFrameStatus> status_;
};

}  // namespace fvl::perception

#pragma once
// Ego poses from what users already have, and the one conversion from camera poses (OpenCV
// camera frame: x right, y down, z forward) to the paper's ground-plane poses (Pose2: x forward,
// z right, yaw positive to the left).
//
// Formats read:
// - pose text files as KITTI odometry and ORB-SLAM2 (SaveTrajectoryKITTI) write them: one
//   camera-to-world matrix per line, 12 numbers (3x4, row-major) or 16 (4x4); also TUM lines
//   "timestamp tx ty tz qx qy qz qw" (ORB-SLAM2's SaveTrajectoryTUM);
// - a CSV logged from the CAN bus with a header row naming a time column ("time", "timestamp" or
//   "t", seconds), a speed column ("speed" m/s, "speed_kmh" or "speed_mph") and a yaw-rate column
//   ("yaw_rate" rad/s or "yaw_rate_deg" deg/s, positive turning left), integrated to poses;
// - KITTI oxts, through fvl::kitti (data/kitti.hpp);
// - ground-pose files "frame yaw x z" (Pose2 per frame), the simulator's ego_poses.txt.

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "fvl/geometry/camera.hpp"
#include "fvl/geometry/ego_motion.hpp"

namespace fvl::perception {

/// A camera's pose: p_world = R p_camera + C, camera frame OpenCV's.
struct CameraPose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d C = Eigen::Vector3d::Zero();
};

/// The camera-to-vehicle mount: the camera looks down by `pitch_rad` (positive = down) from the
/// vehicle's level heading. Rotation taking camera-frame vectors to the level vehicle frame
/// (same axes as the camera: x right, y down, z forward).
Eigen::Matrix3d level_from_camera(double pitch_rad);

/// The camera car's ground-plane poses from camera poses in any fixed world frame: each pose is
/// made relative to the first vehicle frame (so the world's own axes do not matter), the mount
/// pitch removed, then projected on the ground: x = forward distance (camera z), z = rightward
/// (camera x), yaw = heading angle, positive to the left. The first pose is (0, 0, 0).
std::vector<Pose2> ground_poses(const std::vector<CameraPose>& camera_poses, double pitch_rad = 0);

/// ground_poses() one pose at a time, as a live drive delivers them: the n-th add() returns the
/// n-th pose ground_poses() gives for the first n poses (the first one (0, 0, 0)).
class GroundPoses {
 public:
  explicit GroundPoses(double pitch_rad = 0);
  Pose2 add(const CameraPose& pose);

 private:
  Eigen::Matrix3d L_, R0_;
  Eigen::Vector3d C0_;
  bool started_ = false;
  double last_yaw_ = 0;
};

/// Reads a pose text file (3x4, 4x4 or TUM lines, see the header comment). Throws InputError
/// naming the file and line on a malformed line or a matrix that is not a rotation.
std::vector<CameraPose> read_pose_file(const std::filesystem::path& path);
/// Writes 3x4 camera-to-world matrices, one per line, as KITTI odometry does (atomically).
void write_pose_file(const std::filesystem::path& path, const std::vector<CameraPose>& poses);

/// Reads a ground-pose file: '#' comment lines, then "frame yaw x z" per line (space or comma
/// separated), Pose2 in one fixed world frame, frames consecutive. Throws InputError naming the
/// file and line on a malformed line or a frame out of sequence.
std::vector<Pose2> read_ground_pose_file(const std::filesystem::path& path);
/// Writes a ground-pose file (a '#' header line, then "frame yaw x z" from `first_frame` on), atomically.
void write_ground_pose_file(const std::filesystem::path& path, const std::vector<Pose2>& poses, int first_frame = 1);

/// Poses re-expressed in the vehicle frame of the first one (so that it is (0, 0, 0)), yaw kept
/// continuous through +-pi.
std::vector<Pose2> rebase_on_first(const std::vector<Pose2>& poses);

/// One CAN record.
struct CanRecord {
  double time = 0;      ///< s
  double speed = 0;     ///< m/s
  double yaw_rate = 0;  ///< rad/s, positive to the left
};
std::vector<CanRecord> read_can_csv(const std::filesystem::path& path);

/// Integrates speed and yaw rate (midpoint rule between records: the heading at the middle of
/// each interval carries the distance) and samples the poses at `times` (linear interpolation,
/// clamped to the log's span). Pose2: x forward, z right, yaw positive left.
std::vector<Pose2> integrate_can(const std::vector<CanRecord>& records, const std::vector<double>& times);

/// Ego poses of a video's frames from an odometry file, whichever kind it is: a pose text file
/// (one pose per frame), a CAN CSV (frame i at time first_time + i / fps), a KITTI oxts file or
/// folder (one record per frame), a ground-pose file (one per frame). The poses start at (0, 0, 0). `frames` is the number of frames wanted; a file with fewer
/// poses is an error naming the file.
std::vector<Pose2> read_ego_poses(const std::filesystem::path& path, int frames, double fps, double pitch_rad = 0);

/// Ego poses by frame number, for frames numbered as a detection file numbers them (fvl predict
/// --poses): a ground-pose file's "frame yaw x z" lines as written (any frames, each once, not
/// re-based), or KITTI oxts (a folder, or a file of 30-number records) as frames 0, 1, ... through
/// data/kitti.hpp's oxts_to_poses. Errors name the file and line.
std::map<int, Pose2> read_ego_poses_by_frame(const std::filesystem::path& path);

// ---------------------------------------------------------------------------------------------
// Camera intrinsics

/// Horizontal field of view assumed for a video without calibration: 80 degrees, that of KITTI's
/// colour cameras (81 degrees) and of common forward ADAS cameras and dashcams after undistortion
/// (60-100 degrees), so visual odometry's rotation error stays small when the true value is
/// anywhere in that range.
inline constexpr double kDefaultHorizontalFovDeg = 80.0;
/// Camera height above the road assumed without calibration: 1.5 m, a windscreen-mounted camera
/// on a passenger car (KITTI's is 1.65 m).
inline constexpr double kDefaultCameraHeightM = 1.5;
/// KITTI's camera height above the road (its calib files do not carry it).
inline constexpr double kKittiCameraHeightM = 1.65;

struct CameraInfo {
  PinholeCamera camera;
  double fps = 10;
  double height_m = kDefaultCameraHeightM;  ///< camera above the ground plane
  double pitch_deg = 0;                     ///< looking down, degrees
  std::string source;                       ///< where the values came from, for the log
};

/// The stated default for an image size: principal point at the centre, kDefaultHorizontalFovDeg.
CameraInfo default_camera(int width, int height);
/// Reads a camera file: a JSON object {"fx","fy","cx","cy", optional "width","height","fps",
/// "camera_height_m","pitch_deg"} (the simulator's camera.json), or a KITTI calib file (P2).
/// `width` and `height` are the frames' size (a JSON file's own size, when given, must match).
CameraInfo read_camera(const std::filesystem::path& path, int width, int height);

}  // namespace fvl::perception

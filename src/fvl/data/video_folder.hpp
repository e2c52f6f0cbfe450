#pragma once
// The files of one video's folder: what `fvl simulate` writes for each video (sim/simulator.hpp)
// and `fvl extract`, `fvl perception-eval`, `fvl predict` and the demo read. Readers also take the
// names other datasets give the same things (MOT Challenge, KITTI odometry):
//
//   frames/          the images, 000001.png ... (MOT: img1/, KITTI odometry: image_0/)
//   detections.txt   detections, MOT text (MOT: det.txt or det/det.txt)
//   gt.txt           true boxes with track ids, MOT text
//   ego_poses.txt    true ego poses, "frame yaw x z" (KITTI odometry: poses.txt, camera matrices)
//   odometry.txt     the car's odometry, camera-to-world matrices (or can.csv, a CAN log)
//   camera.json      intrinsics, camera height and pitch (KITTI: calib.txt)
//   motion/          the true flow map of each frame, <frame>.flo
//   flow/            precomputed flow maps, <frame stem>.flo (FlowNet2, RAFT)

#include <filesystem>
#include <optional>

namespace fvl {

struct VideoFolder {
  // The names the simulator writes.
  static constexpr const char* kFrames = "frames";
  static constexpr const char* kDetections = "detections.txt";
  static constexpr const char* kTruth = "gt.txt";
  static constexpr const char* kEgoPoses = "ego_poses.txt";
  static constexpr const char* kOdometry = "odometry.txt";
  static constexpr const char* kCamera = "camera.json";
  static constexpr const char* kMotion = "motion";
  static constexpr const char* kFlow = "flow";
  // Other datasets' names for the frames folder.
  static constexpr const char* kMotFrames = "img1";
  static constexpr const char* kKittiOdometryFrames = "image_0";

  std::filesystem::path dir;

  /// frames/, else img1/, else image_0/; frames/ when none is a folder.
  std::filesystem::path frames() const;
  /// detections.txt, else det.txt, else det/det.txt; detections.txt when none exists.
  std::filesystem::path detections() const;
  std::filesystem::path truth() const { return dir / kTruth; }
  /// ego_poses.txt, else poses.txt; none when neither exists.
  std::optional<std::filesystem::path> ego_poses() const;
  /// odometry.txt, else can.csv; none when neither exists.
  std::optional<std::filesystem::path> odometry() const;
  /// camera.json, else calib.txt; none when neither exists.
  std::optional<std::filesystem::path> camera() const;
  std::filesystem::path motion() const { return dir / kMotion; }
  /// flow/ when it is a folder.
  std::optional<std::filesystem::path> flow() const;
};

}  // namespace fvl

#pragma once
// KITTI multi-object tracking: label_02 ground-truth tracks, calib files, and the GPS/IMU oxts
// files of a sequence turned into ego poses. See docs/DATA.md for the layout.

#include <array>
#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "fvl/data/track.hpp"
#include "fvl/geometry/camera.hpp"

namespace fvl::kitti {

/// One line of a label_02 file.
struct Label {
  int frame = 0, track_id = -1;
  std::string type;
  double truncated = 0;  ///< tracking labels: 0 not, 1 partly, 2 heavily truncated (-1 DontCare)
  int occluded = 0;      ///< 0 visible, 1 partly, 2 largely occluded, 3 unknown
  double alpha = 0;
  Box box;               ///< from x1 y1 x2 y2
};

/// Parses a label_02 file; a malformed line throws InputError "<file>:<line>: ...".
std::vector<Label> read_labels(const std::filesystem::path& file);

struct LabelFilter {
  std::set<std::string> classes{"Car", "Van", "Truck"};
  double max_truncation = 2.0;  ///< keep labels with truncated <= this (2 keeps all)
  int max_occlusion = 3;        ///< keep labels with occluded <= this
};

/// Calibration: the rectified left colour camera P2 as a pinhole camera (P0, the left grey camera,
/// in a KITTI odometry calib file without P2).
struct Calib {
  std::array<double, 12> P2{};
  PinholeCamera camera(int width, int height) const;
};
Calib read_calib(const std::filesystem::path& file);

/// One oxts record (the fields used): latitude, longitude (degrees), altitude (m), roll, pitch,
/// yaw (rad; yaw 0 = east, counter-clockwise positive).
struct Oxts {
  double lat = 0, lon = 0, alt = 0, roll = 0, pitch = 0, yaw = 0;
};
/// Reads an oxts folder of per-frame files (data/0000000000.txt, ...) or a tracking-benchmark
/// oxts/NNNN.txt file with one line per frame.
std::vector<Oxts> read_oxts(const std::filesystem::path& path);
/// Ego poses in the paper's frame from oxts records, with KITTI's Mercator projection (scale from
/// the first latitude): world x east, world z south (so that x forward, z right holds for a car
/// heading east at yaw 0), yaw counter-clockwise positive as in oxts; positions relative to the
/// first record.
std::vector<Pose2> oxts_to_poses(const std::vector<Oxts>& records);

/// The standard split of the 21 training sequences (README): train and validation.
const std::vector<std::string>& standard_train_sequences();
const std::vector<std::string>& standard_validation_sequences();

struct LoadOptions {
  LabelFilter filter;
  /// Which sequences to read (names "0000".."0020"); empty = every label file in the folder.
  std::vector<std::string> sequences;
  /// Image size when the folder has no image_02 to read it from.
  int default_width = 1242, default_height = 375;
  double fps = 10;
};

/// Reads a KITTI tracking folder (label_02/, and calib/, oxts/, image_02/ when present) into tracks:
/// one track per (sequence, track id), frames in order, boxes from the labels; ego poses when the
/// oxts of the sequence exist. Splits: the standard train sequences are Train, the validation ones
/// Test (results are reported on KITTI's validation sequences).
TrackSet load(const std::filesystem::path& root, const LoadOptions& options = {});

/// True when `root` looks like a KITTI tracking folder (has label_02/).
bool is_kitti_folder(const std::filesystem::path& root);

}  // namespace fvl::kitti

#pragma once
// KITTI multi-object tracking: label_02 ground-truth tracks, a tracker's results for the same
// sequences (KITTI's tracking results format or MOT Challenge's), calib files, and the GPS/IMU
// oxts files of a sequence turned into ego poses. See docs/DATA.md for the layout.

#include <array>
#include <cstddef>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "fvl/data/track.hpp"
#include "fvl/geometry/camera.hpp"

namespace fvl::kitti {

/// One line of a label_02 file or of a tracker's results.
struct Label {
  int frame = 0, track_id = -1;  ///< KITTI frames count from 0
  /// The KITTI class (Car, Van, Truck, Pedestrian, Person, Cyclist, Tram, Misc, DontCare;
  /// canonical_class() of what the file says), another name as written, or empty: unknown (MOT
  /// results carry no class).
  std::string type;
  double truncated = 0;  ///< tracking labels: 0 not, 1 partly, 2 heavily truncated (-1 DontCare, trackers)
  int occluded = 0;      ///< 0 visible, 1 partly, 2 largely occluded, 3 unknown (-1 trackers)
  double alpha = 0;
  Box box;               ///< from x1 y1 x2 y2
  double score = std::numeric_limits<double>::quiet_NaN();  ///< a tracker's confidence; NaN in labels
  long line = 0;         ///< line of its file
};

/// Parses a label_02 file, or a tracker's results in the same format: 17 space-separated fields,
/// 18 with a score, 19 with one more (a number, not read), as trackers write them. The type is a
/// class name in any case ("Car", "car") or a class id as TrackEval's KITTI converter numbers
/// them (1 Car, 2 Van, 3 Truck, 4 Pedestrian, 5 Person, i.e. sitting, 6 Cyclist, 7 Tram, 8 Misc,
/// 9 DontCare). A malformed line throws InputError "<file>:<line>: ..." saying what was expected.
std::vector<Label> read_labels(const std::filesystem::path& file);

/// One of KITTI tracking's class names in its own spelling ("car" -> "Car", "DONTCARE" ->
/// "DontCare"); any other name unchanged.
std::string canonical_class(const std::string& name);

/// The formats a track file may be in, recognised by content (read_track_file).
enum class TrackFormat {
  KittiLabels,   ///< 17 blank-separated fields: label_02, or results without a score
  KittiResults,  ///< 18 or 19 fields: with the tracker's score (and one more)
  Mot,           ///< MOT Challenge `frame,id,x,y,w,h,score,...`, frames from 1
};
const char* to_string(TrackFormat f);

struct TrackFile {
  TrackFormat format = TrackFormat::KittiLabels;
  std::vector<Label> labels;  ///< in KITTI frames (from 0)
};

/// Reads one sequence's tracks: a label_02 file, KITTI tracking results, or MOT Challenge results
/// (read_detections' MOT variants, 6 to 10 fields), told apart by the first data line: a comma or
/// 6 to 10 fields is MOT, 17 to 19 fields KITTI. MOT frames count from 1 and become KITTI frame
/// f - 1; a MOT line needs a track id (-1, a detection, is an error) and its class, when one is
/// given, is MOT's (1 Pedestrian, 3 Car, ...; -1 unknown). Errors name the file and line.
TrackFile read_track_file(const std::filesystem::path& file);

struct LabelFilter {
  std::set<std::string> classes{"Car", "Van", "Truck"};  ///< canonical_class() names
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

/// The standard split of the 21 training sequences (docs/DATA.md): train and validation.
const std::vector<std::string>& standard_train_sequences();
const std::vector<std::string>& standard_validation_sequences();

struct LoadOptions {
  LabelFilter filter;
  /// Which sequences to read (names "0000".."0020"); empty = every track file of the sources.
  std::vector<std::string> sequences;
  /// Where the boxes come from: folders of one track file per sequence, `<sequence>.txt`
  /// (read_track_file: labels, a tracker's KITTI results or MOT results); empty: root/label_02.
  /// Every folder must hold every sequence read. With several folders, a sequence's tracks from
  /// all of them are one video (so a split by video keeps a sequence on one side with all its
  /// trackers' tracks), the k-th folder's (from 0) track ids raised by kTrackIdStride * k.
  std::vector<std::filesystem::path> tracks;
  /// Where the oxts are: a folder of `<sequence>.txt` (KITTI's data_tracking_oxts layout) or of
  /// `<sequence>/` raw-data folders; empty: root/oxts. A sequence without one has no ego poses;
  /// a folder given here that has none of the sequences read is an error.
  std::filesystem::path oxts;
  /// Image size when the folder has no image_02 to read it from.
  int default_width = 1242, default_height = 375;
  double fps = 10;
};

/// The track id offset of the k-th track folder when several are read (LoadOptions::tracks).
inline constexpr int kTrackIdStride = 1000000;

/// What load() read from one track folder: every non-blank line is a box kept or one counted
/// under the reason it was left out.
struct SourceSummary {
  std::filesystem::path folder;
  std::set<TrackFormat> formats;
  std::size_t files = 0, lines = 0;
  std::map<std::string, std::size_t> kept;     ///< boxes kept, by class ("" unknown)
  std::map<std::string, std::size_t> skipped;  ///< boxes left out, by reason ("class Pedestrian", ...)
  std::size_t kept_total() const;
  std::size_t skipped_total() const;
};

struct LoadSummary {
  std::vector<SourceSummary> sources;
  std::vector<std::string> sequences;      ///< read
  std::vector<std::string> ego_sequences;  ///< of those, with oxts
  std::filesystem::path oxts;              ///< the oxts folder looked in
  /// For the user: per source the files, lines, the boxes kept by class and the lines skipped by
  /// reason; which sequences have ego-motion.
  std::string text() const;
};

/// Reads a KITTI tracking folder (label_02/ or the LoadOptions::tracks folders, and image_02/ and
/// oxts/ when present) into tracks: one track per (sequence, source, track id), frames in order;
/// ego poses when the oxts of the sequence exist. Splits: the standard train sequences are Train,
/// the validation ones Test (results are reported on KITTI's validation sequences). `summary`, when
/// given, receives what was kept and skipped.
TrackSet load(const std::filesystem::path& root, const LoadOptions& options = {}, LoadSummary* summary = nullptr);

/// True when `root` looks like a KITTI tracking folder (has label_02/).
bool is_kitti_folder(const std::filesystem::path& root);

}  // namespace fvl::kitti

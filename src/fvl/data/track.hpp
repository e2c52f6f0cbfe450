#pragma once
// Tracks in the paper's notation: one vehicle's boxes X_t over consecutive frames of one video,
// with, when known, its motion-appearance feature O_t (5x5 ROI-pooled dense flow) and the pose
// of the camera car, from which the future ego-motion E_t is computed.

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "fvl/geometry/box.hpp"
#include "fvl/geometry/ego_motion.hpp"

namespace fvl {

/// O_t in R^50: the flow map ROI-pooled to 5x5 cells, row-major (top row first, left to right),
/// each cell (u, v) in pixels per frame. The layout of the published HEV-I `flow` (N, 5, 5, 2).
inline constexpr int kFlowGrid = 5;
inline constexpr int kFlowDim = kFlowGrid * kFlowGrid * 2;
using FlowFeature = std::array<float, kFlowDim>;

/// Which side of the by-video split a video is on. Splits are always by video, never by window.
enum class Split { Unassigned, Train, Test };
const char* to_string(Split s);
/// Parses "train", "test", "unassigned"; throws InputError naming `where` otherwise.
Split parse_split(const std::string& s, const std::string& where);

struct VideoInfo {
  std::string name;
  int width = 0, height = 0;   ///< image size, pixels
  double fps = 10;             ///< frame rate
  std::string source;          ///< "kitti", "simulator", "extract", "hevi", ...
  Split split = Split::Unassigned;
};

struct Track {
  std::string video;  ///< VideoInfo::name of its video
  int id = 0;         ///< track id, unique within the video
  std::string label;  ///< object class ("Car", "Van", "Truck"); may be empty
  int width = 0, height = 0;  ///< image size of its video, pixels
  double fps = 10;            ///< frame rate of its video

  std::vector<int> frames;        ///< frame ids, strictly increasing; a jump is a missing frame
  std::vector<Box> boxes;         ///< X_t, one per frame, pixels
  std::vector<FlowFeature> flow;  ///< O_t, one per frame, or empty when unknown
  std::vector<Pose2> ego;         ///< camera car's pose per frame in one fixed frame per video, or empty

  std::size_t size() const { return frames.size(); }
  bool has_flow() const { return !flow.empty(); }
  bool has_ego() const { return !ego.empty(); }

  /// Throws InputError, with `where` and the frame at fault, for an empty track, per-frame arrays
  /// of different lengths, frame ids not strictly increasing, or a box that is NaN, infinite or of
  /// non-positive size, or a NaN in flow or ego pose.
  void validate(const std::string& where) const;
};

/// A dataset: its videos (with their split) and all their tracks.
struct TrackSet {
  std::vector<VideoInfo> videos;
  std::vector<Track> tracks;

  const VideoInfo* find_video(const std::string& name) const;
  Split split_of(const Track& t) const;
  /// The tracks on one side of the split (copies; a dataset fits in memory many times over).
  TrackSet subset(Split s) const;
  /// Validates every track and that each track's video is listed; `where` prefixes errors.
  void validate(const std::string& where) const;
};

/// Assigns splits by video: a seeded random `train_fraction` of the videos (rounded, at least one
/// on each side when there are two or more) to Train, the rest to Test. The paper: 70% / 30%.
void split_by_video(TrackSet& set, double train_fraction, unsigned seed);

}  // namespace fvl

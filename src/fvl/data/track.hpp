#pragma once
// Tracks in the paper's notation: one vehicle's boxes X_t over consecutive frames of one video,
// with, when known, its motion-appearance feature O_t (5x5 ROI-pooled dense flow) and the pose
// of the camera car, from which the planned ego-motion E_t is computed.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "fvl/geometry/box.hpp"
#include "fvl/geometry/ego_motion.hpp"

namespace fvl {

/// O_t in R^50: the flow map ROI-pooled to 5x5 cells, row-major (top row first, left to right),
/// each cell (u, v) in pixels per frame. The layout of the published HEV-I `flow` (N, 5, 5, 2).
///
/// Which motion O_t describes (the one definition; the simulator's true features, `fvl extract`,
/// `fvl predict` and the online predictor all follow it): the motion from frame t-1 to frame t,
/// on frame t's pixel grid, sampled around X_t. For a pixel p of frame t that shows a surface
/// point which frame t-1 showed at q, the flow at p is p - q (so the flow of a vehicle moving
/// right is positive u, as forward flow would be). A perception stage computes it as the flow from
/// frame t to frame t-1, negated (perception::causal_flow). O_t thus uses frames t-1 and t only,
/// and the last observed O_{t0} of a window never sees the prediction horizon (the paper: "image
/// evidence observed from the past tau frames").
/// Frame 0 of a video has no predecessor: O_0 reuses the map of frame 1 (the pair 0 -> 1, on frame
/// 1's grid) sampled at X_0. No window ends at frame 0 (tau >= 2), so no window sees its future.
inline constexpr int kFlowGrid = 5;
inline constexpr int kFlowDim = kFlowGrid * kFlowGrid * 2;
using FlowFeature = std::array<float, kFlowDim>;

/// The name of the convention above in a track store's metadata (data/store.hpp). Stores written
/// before it (by fvl 0.1, where O_t was the flow of the pair t -> t+1 and so looked one frame into
/// the future) carry no name and their flow is refused for the models that read it.
inline constexpr const char* kFlowConvention = "previous-to-current";
/// The convention name of stores imported from the published HEV-I features
/// (scripts/hevi_to_store.py): the authors' own FlowNet2 features, used as published.
inline constexpr const char* kFlowConventionHevi = "hevi-published";
/// Whether flow of this convention may feed a model (ours or the published HEV-I features).
bool is_accepted_flow_convention(const std::string& name);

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
  /// What the tracks' flow features O_t mean (kFlowConvention); empty for a store written before
  /// the convention was recorded.
  std::string flow_convention = kFlowConvention;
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
  /// Per frame, 1 where the box was not observed but interpolated between observations before and
  /// after it (perception's gap filling), or empty when every box was observed. Such a box knows a
  /// later frame, so no window ends there (data/window.hpp); it may be a target or an earlier input.
  std::vector<std::uint8_t> interpolated;

  std::size_t size() const { return frames.size(); }
  bool has_flow() const { return !flow.empty(); }
  bool has_ego() const { return !ego.empty(); }
  bool is_interpolated(std::size_t i) const { return !interpolated.empty() && interpolated[i] != 0; }

  /// Throws InputError, with `where` and the frame at fault, for an empty track, per-frame arrays
  /// of different lengths (interpolated flags included), frame ids not strictly increasing, or a box that is NaN, infinite or of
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
/// on each side when there are two or more, unless train_fraction >= 1: all Train) to Train, the
/// rest to Test. The paper: 70% / 30%.
void split_by_video(TrackSet& set, double train_fraction, unsigned seed);

}  // namespace fvl

#pragma once
// Recorded videos through the online predictor, as the car would have run it: a video's tracks
// (from the track store, or freshly extracted from frames and detections) become one OnlineFrame
// per camera frame, and every predictor steps through them in order.
//
// The car's plan: a recorded video has no planner, so the planned ego-motion at frame t is
// what the car then did, E_{t+1..t+delta} from the recorded poses (as the paper does, and as the
// offline windows are built). Past the last recorded pose the motion of the last recorded step is
// continued (constant speed and yaw rate), so that -E models still predict in the last delta
// frames; no true future exists there to compare with.

#include <functional>
#include <optional>
#include <vector>

#include "fvl/data/track.hpp"
#include "fvl/online/online_predictor.hpp"

namespace fvl {

/// The camera car's pose at every frame `first` .. `last` from its tracks' ego poses (all tracks
/// of one video carry the same camera poses), linearly interpolated over frames without tracks
/// and held beyond the first and last frames with tracks. Empty when no track has poses.
std::vector<Pose2> video_poses(const std::vector<Track>& tracks, int first, int last);

/// E_{t+1..t+delta} at index `i` of `poses` (consecutive frames): the poses after i in the car's
/// frame at i, the last recorded step continued past the end (see above).
std::vector<Pose2> planned_ego_at(const std::vector<Pose2>& poses, int i, int delta);

/// The frames of one video, one OnlineFrame at a time.
class VideoReplay {
 public:
  /// `tracks`: one video's tracks (pointers stay valid for the replay); `poses`: per frame
  /// first..last (video_poses) or empty; `delta`: the plan's length (0: no plan).
  VideoReplay(std::vector<const Track*> tracks, std::vector<Pose2> poses, int first, int last, int delta);

  int first() const { return first_; }
  int last() const { return last_; }
  /// The next frame, or nullopt after `last`. Flow is filled when every track present has it.
  /// Causal, as a car would have had the frame: a track whose box at this frame was
  /// interpolated (Track::interpolated: its tracker filled a gap with a later frame's box) is
  /// absent at this frame, and its filled boxes come with the frame that ended the gap
  /// (TrackedBox::filled), so an online predictor with OnlineOptions::max_gap >= max_gap() reads
  /// exactly the offline windows' inputs.
  std::optional<OnlineFrame> next();
  /// The longest run of interpolated boxes of the tracks.
  int max_gap() const;

  /// Track `id`'s boxes at frames f - past + 1 .. f of its current run (as many as it has), and
  /// the true future f + 1 .. f + future while the run continues.
  struct History {
    std::vector<Box> past, future;
  };
  History history(int id, int frame, int past, int future) const;

 private:
  std::vector<const Track*> tracks_;
  std::vector<std::size_t> cursor_;
  std::vector<Pose2> poses_;
  int first_, last_, frame_, delta_;
};

/// The first and last frame numbers of the tracks.
std::pair<int, int> frame_range(const std::vector<const Track*>& tracks);

}  // namespace fvl

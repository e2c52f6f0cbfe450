#pragma once
// Samples of the ego-motion predictor (models/ego_model.hpp): one per video time step, not per
// track window. The camera car's motion is a property of the video: a window per track would
// repeat each time step once per vehicle in view (weighting busy scenes and teaching nothing
// new) and would miss the steps where no vehicle is tracked. A sample at t0 needs the car's pose
// at every frame t0-tau+1 .. t0+delta; the poses of a video are gathered from its tracks (all
// tracks of a video carry the same camera poses), and a frame no track covers splits the video
// into runs, as a missing frame splits a track (no interpolation: a training target must be a
// recorded pose).

#include <cstdint>
#include <string>
#include <vector>

#include <torch/types.h>

#include "fvl/data/track.hpp"
#include "fvl/data/window.hpp"

namespace fvl {

struct EgoWindows {
  torch::Tensor past;    ///< [N, tau, 3] float32: the poses t0-tau+1 .. t0 in the frame at t0 (past_ego_motion)
  torch::Tensor future;  ///< [N, delta, 3] float32: E_{t0+1..t0+delta} (planned_ego_motion), the target
  std::vector<std::string> videos;  ///< per sample
  std::vector<int> frames;          ///< per sample: t0's frame id
  double fps = 10;                  ///< of the first video (for the horizons in seconds)

  std::int64_t size() const { return past.defined() ? past.size(0) : 0; }
  /// The samples whose video is (keep = true) or is not (keep = false) in `videos`.
  EgoWindows of_videos(const std::vector<std::string>& videos, bool keep) const;
};

/// The past ego-motion of a window: poses[0..n-1] are world poses of consecutive frames, the last
/// one at t0; returns the pose of each in the vehicle frame at t0 (the last entry is zero), as
/// make_batch() fills WindowBatch::past_ego, which the ego-motion predictor reads.
std::vector<Pose2> past_ego_motion(const std::vector<Pose2>& poses);

/// The camera car's pose per frame of each video, from its tracks: video name -> (frame, pose),
/// frames increasing. Videos without ego poses are left out. Two tracks that disagree on a frame's
/// pose by more than 1 mm or 1e-4 rad are an InputError naming the video, the tracks and the frame.
std::vector<std::pair<std::string, std::vector<std::pair<int, Pose2>>>> video_ego_poses(const TrackSet& set);

/// Every time step of every video with ego poses that has tau past and delta future poses, every
/// `spec.stride`-th of a run.
EgoWindows make_ego_windows(const TrackSet& set, const WindowSpec& spec);

}  // namespace fvl

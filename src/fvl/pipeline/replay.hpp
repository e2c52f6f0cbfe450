#pragma once
// A recorded video's tracks (a track store's, as `fvl extract` wrote them) replayed as the
// pipeline's frames: each frame the tracks present with their stored O_t, the car's pose, and its
// planned E from the recorded poses (online/replay.hpp: causal, a track's gap-filled boxes come
// with the frame that ended the gap), and the camera image when a folder or video of the frames
// is given (to draw on). What `fvl predict --store` runs.

#include <filesystem>
#include <memory>
#include <optional>
#include <vector>

#include "fvl/data/track.hpp"
#include "fvl/online/replay.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/pipeline/perception.hpp"

namespace fvl::pipeline {

class StoreReplay : public Perceiver {
 public:
  /// `tracks`: one video's (kept by the replay); `frames`: its images (a folder, by frame number,
  /// gaps allowed, or a video file), or empty for none; `plan_frames`: the length of the planned
  /// E to deliver (0: none). Frames run from the tracks' first frame to their last.
  StoreReplay(const VideoInfo& video, std::vector<Track> tracks, const std::filesystem::path& frames, int plan_frames);

  std::optional<Perceived> next() override;
  void stop() override { stopped_ = true; }
  const VideoInfo& video() const override { return video_; }
  int frames() const override { return delivered_; }
  std::optional<int> frame_count() const override { return last_ - first_ + 1; }
  /// The longest run of gap-filled boxes (VideoReplay::max_gap): what the predictors' max_gap
  /// must reach.
  int max_gap() const { return replay_->max_gap(); }

 private:
  VideoInfo video_;
  std::vector<Track> tracks_;
  std::optional<VideoReplay> replay_;
  std::optional<perception::FrameSource> images_;
  int first_ = 0, last_ = -1, delivered_ = 0;
  bool stopped_ = false;
};

}  // namespace fvl::pipeline

#pragma once
// The live outputs of `fvl run`, each written as soon as a frame is done:
//
// - JSON Lines (JsonLines): one object per frame, flushed at once, so a consumer reading the
//   pipe sees every frame when it is done:
//     {"frame": 42, "index": 41, "time": 4.1, "latency_ms": 61.3, "dropped": 0,
//      "pose": [yaw, x, z],                                  (when the car's pose is known)
//      "tracks": [{"id": 7, "confirmed": true, "box": [cx, cy, w, h],
//                  "predictions": {"RNN-ED-XOE": {"observed": 14, "warming_up": false,
//                                                 "boxes": [[cx, cy, w, h], ...]}}}]}
//   `time` is the frame's time in the video (its number over the frame rate), `latency_ms` the
//   time from its arrival to its predictions, `dropped` the frames the source dropped just
//   before it; boxes in pixels, `boxes` one per future frame t+1 .. t+delta. A track the models
//   do not predict yet (fewer than tau frames seen) has no entry in "predictions". A sampling
//   model asked for samples (PredictOptions::samples) adds "samples": K futures, each a list of
//   boxes as `boxes`.
// - LiveVideo: each frame drawn at once (the past trail and each model's prediction; no true
//   future, which is not known yet) into an MP4 and/or a window on the screen.
//
// Both close cleanly on a stop, an error or the end of the stream: the last line is whole, the
// video file is finished.

#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "fvl/online/draw.hpp"
#include "fvl/pipeline/run.hpp"

namespace fvl::pipeline {

class JsonLines : public Sink {
 public:
  /// "-" writes to standard output; a file is created (its folder too) and replaced.
  explicit JsonLines(std::filesystem::path path);
  ~JsonLines() override;
  void begin(const RunInfo& info) override;
  void frame(const FrameOutput& out) override;
  void end(const RunStats& stats) override;
  /// The line of one frame (without its newline).
  static std::string line(const FrameOutput& out, const RunInfo& info);

 private:
  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
  bool own_ = false;
  RunInfo info_;
};

struct LiveVideoOptions {
  std::filesystem::path mp4;  ///< empty: no video file
  bool window = false;        ///< show the frames on the screen (needs a display)
  draw::Style style;
};

class LiveVideo : public Sink {
 public:
  explicit LiveVideo(LiveVideoOptions options);
  ~LiveVideo() override;
  void begin(const RunInfo& info) override;
  void frame(const FrameOutput& out) override;
  void end(const RunStats& stats) override;
  bool wants_images() const override { return true; }
  /// Frames written to the video file.
  int frames() const;

 private:
  LiveVideoOptions options_;
  RunInfo info_;
  std::unique_ptr<draw::VideoFile> file_;
  std::map<int, std::vector<std::pair<int, Box>>> trails_;  ///< id -> (frame, box), the last tau
  bool ended_ = false;
};

}  // namespace fvl::pipeline

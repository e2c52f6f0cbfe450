#pragma once
// Windows of tau past and delta future frames cut from tracks, and batches of them as tensors.
// A window never bridges a gap in frame ids: a missing frame splits a track into runs.

#include <span>
#include <string>
#include <vector>

#include <torch/types.h>

#include "fvl/data/track.hpp"

namespace fvl {

/// The paper's tau and delta, in the one type every holder of them is: a model's configuration
/// (ModelConfig, EgoConfig) is the horizon it was trained for, a WindowSpec the horizon its
/// windows are cut to, and check_horizon() the one rule for where they meet.
struct Horizon {
  int past = 10;    ///< tau: observed frames, t0-tau+1 .. t0 (1 s at 10 fps)
  int future = 10;  ///< delta: predicted frames, t0+1 .. t0+delta
  int length() const { return past + future; }
  const Horizon& horizon() const { return *this; }
  bool operator==(const Horizon&) const = default;
  /// "past 10 future 10"
  std::string text() const;
};

/// InputError at `where` unless `trained` is `asked`: "<what> was trained on past 10 future 10,
/// but <asker> uses past 8 future 10".
void check_horizon(const Horizon& trained, const Horizon& asked, const std::string& where, const std::string& what,
                   const std::string& asker);

struct WindowSpec : Horizon {
  int stride = 1;   ///< frames between the starts of consecutive windows of a run
};

/// A window: track `track` of its TrackSet, frames [start, start + spec.length()) of that track.
/// The last observed frame t0 is track.frames[start + past - 1].
struct Window {
  int track = 0;
  int start = 0;
};

/// All windows of the tracks, runs of consecutive frame ids only, in track order. A window whose
/// last observed frame t0 holds an interpolated box (Track::interpolated) is left out: that box
/// was made from a frame after t0, and the inputs of a window may only know frames up to t0.
std::vector<Window> make_windows(const std::vector<Track>& tracks, const WindowSpec& spec);

/// A batch of windows as float32 CPU tensors, B windows:
struct WindowBatch {
  torch::Tensor past_boxes;    ///< X:  [B, tau, 4]   cx, cy, w, h in pixels
  torch::Tensor past_flow;     ///< O:  [B, tau, 50]  undefined unless every window has flow
  /// E:  [B, delta, 3] yaw, x, z of the ego pose at t0+i in the frame at t0: the car's plan, the
  /// one input from after t0; undefined unless every window has ego poses
  torch::Tensor planned_ego;
  torch::Tensor past_ego;      ///<     [B, tau, 3] the same for the past frames t0-tau+1 .. t0 (the last row is zero); Conv1D's ego input
  torch::Tensor future_boxes;  ///< Y:  [B, delta, 4] pixels; ground truth
  torch::Tensor image_size;    ///< [B, 2] width, height in pixels

  std::int64_t size() const { return past_boxes.defined() ? past_boxes.size(0) : 0; }
  bool has_flow() const { return past_flow.defined(); }
  bool has_ego() const { return planned_ego.defined(); }
  /// The windows at `index` (an int64 tensor of positions), in that order.
  WindowBatch select(const torch::Tensor& index) const;
  /// Windows [begin, end).
  WindowBatch slice(std::int64_t begin, std::int64_t end) const;
};

/// Gathers windows into tensors. Flow and ego-motion are filled when every window's track has them.
WindowBatch make_batch(const std::vector<Track>& tracks, std::span<const Window> windows, const WindowSpec& spec);

}  // namespace fvl

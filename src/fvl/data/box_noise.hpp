#pragma once
// How a tracker's boxes differ from reference boxes of the same videos (hand labels): the noise
// `fvl train --jitter` imitates (train/jitter.hpp; docs/METHODS.md "Box jitter"). `fvl stats
// --box-noise` prints it.
//
// Each tracker box is matched to a reference box of its frame (greedy by IoU, at least min_iou;
// boxes interpolated into gaps are left out). Its residual is, in the reference box's units,
//   (cx_t - cx_r) / w_r,   (cy_t - cy_r) / h_r,   log(w_t / w_r),   log(h_t / h_r).
// The residual has a slow part (a tracker's box is off the same way for many frames, in its
// future boxes too) and a part that changes from frame to frame, which is what a model misreads
// as motion. The frame-to-frame part is measured on consecutive frames at which one tracker track
// is matched to one reference track: the robust std of the residual's differences over sqrt 2 is
// the std of independent per-frame noise with those differences.

#include <array>
#include <cstddef>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "fvl/data/track.hpp"

namespace fvl {

struct BoxNoise {
  double min_iou = 0.5;
  std::size_t matched = 0;  ///< tracker boxes matched to a reference box
  std::size_t pairs = 0;    ///< consecutive matched frames of one tracker track and one reference track
  /// Per coordinate of the residual (cx / w, cy / h, log w, log h):
  std::array<double, 4> median{};    ///< the median residual (the tracker's bias)
  std::array<double, 4> spread{};    ///< its robust std (1.4826 x the median absolute deviation)
  std::array<double, 4> jitter{};    ///< the robust std of the frame-to-frame differences / sqrt 2
  std::array<double, 4> lag1{};      ///< 1 - jitter^2 / spread^2: the residual's lag-1 autocorrelation
  std::array<double, 4> tails{};     ///< share of the differences beyond 3 of their robust std (Gaussian: 0.27%)
  std::array<double, 4> tail_rms{};  ///< the rms of those differences over their robust std

  /// `fvl train` options with this noise: --jitter (the centre's mean jitter), --jitter-size
  /// (the size's) and --jitter-outliers (the smaller tail share of the centre's coordinates).
  std::string train_options() const;
  /// The table, a line per statistic, and train_options().
  std::string format_text() const;
  nlohmann::json to_json() const;
};

/// The noise of `tracked`'s boxes against `reference`'s in the videos both have (by name). An
/// InputError at `where` when no box matches.
BoxNoise measure_box_noise(const TrackSet& tracked, const TrackSet& reference, const std::string& where,
                           double min_iou = 0.5);

}  // namespace fvl

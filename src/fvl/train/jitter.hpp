#pragma once
// Detector-like noise on the observed boxes of training windows (`fvl train --jitter`): hand
// labels are smooth frame to frame, a detector + tracker's boxes are not, and a model trained on
// labels reads that jitter as motion. Each epoch perturbs the past boxes X of every training
// window afresh; the future boxes Y stay the truth, so the model learns to see through the noise.
// The training target (Y - X_t0) / (W, H, W, H) is taken from the perturbed X_t0, as it is at
// prediction time, where the offsets are added to the tracker's own last box.
//
// The noise model, per past frame and independently of every other frame:
//   cx += centre * w * n1,   cy += centre * h * n2,   w *= exp(size * n3),   h *= exp(size * n4)
// with n ~ N(0, 1) and w, h the frame's own box; with probability `outliers` the frame is an
// outlier (a detection off the car) and its four draws are `outlier_scale` times larger. Each
// epoch a seeded `share` of the windows is perturbed and the others are left as they are, so a
// model trained on smooth boxes (labels) and jittery ones learns to tell them apart.
// docs/METHODS.md ("Box jitter") says how the defaults of `fvl train --help` were fitted to the
// frame-to-frame residual of real trackers' boxes against KITTI's labels.
//
// Reproducible: the noise of epoch e is a function of (seed, e) alone, drawn from
// std::mt19937_64 with the distributions written out (core/random.hpp), so a resumed run and
// another standard library see the same noise, and a run without jitter draws nothing.

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>
#include <torch/types.h>

namespace fvl {

struct BoxJitter {
  double centre = 0;         ///< std of the centre's noise, a share of the box's width (x) and height (y)
  double size = 0;           ///< std of the noise of log width and log height
  double outliers = 0;       ///< share of frames whose noise is outlier_scale times larger
  double outlier_scale = 5;  ///< an outlier frame's noise over a normal frame's
  double share = 1;          ///< share of the windows perturbed each epoch (the others as they are)
  std::uint64_t seed = 0;    ///< the noise's own seed (fvl train: --seed unless --jitter-seed)

  /// Whether any noise is drawn (centre or size above 0).
  bool enabled() const { return centre > 0 || size > 0; }
  /// InputError at `where` for a negative or non-finite value or a share above 1.
  void check(const std::string& where) const;
  /// {"centre", "size", "outliers", "outlier_scale", "seed"}, and "share" when below 1.
  nlohmann::json to_json() const;
  /// The object to_json() writes; anything else is an InputError at `where`.
  static BoxJitter from_json(const nlohmann::json& j, const std::string& where);
};

/// A perturbed copy of `past_boxes` ([B, tau, 4] float: cx, cy, w, h in pixels) with the noise of
/// epoch `epoch`. Disabled jitter returns `past_boxes` itself.
torch::Tensor jitter_boxes(const torch::Tensor& past_boxes, const BoxJitter& jitter, int epoch);

}  // namespace fvl

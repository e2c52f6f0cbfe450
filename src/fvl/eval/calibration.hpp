#pragma once
// The spread of a sampling model's futures, chosen on held-out windows so that its predicted
// regions hold what they claim (recalibration, as Kuleshov et al. 2018, "Accurate Uncertainties
// for Deep Learning Using Calibrated Regression", do for regression): each sample's boxes become
//
//   Yhat_k(s) = Yhat_mu + s (Yhat_k - Yhat_mu),    Yhat_mu the model's best guess,
//
// and s is the spread at which the highest-density region of probability `level` (0.9) holds
// that share of the true box points `level` of the windows 1 s ahead (the last step; the regions
// and the KDE as eval/multimodal.hpp measures them). A larger s widens every region, so the
// coverage grows with s, and s is found by bisection in log s.
//
// A calibrated sampler cannot also make one random sample as good as the best guess: were the
// truth Y and a sample Yhat two independent draws of the same distribution with covariance S,
// E||Y - Yhat||^2 = 2 tr S = 2 E||Y - E Y||^2, so one sample's error is about sqrt 2 times that
// of the distribution's mean. docs/RESULTS.md, "Many futures", measures both.

#include <cstdint>
#include <memory>

#include <nlohmann/json.hpp>

#include "fvl/data/window.hpp"
#include "fvl/eval/metrics.hpp"
#include "fvl/models/model.hpp"

namespace fvl {

struct SpreadCalibrationOptions {
  double level = 0.9;              ///< the region's nominal probability
  int samples = 200;               ///< futures per window (the KDE's and the region's)
  std::int64_t max_windows = 2000; ///< windows used, evenly spaced over the given ones (0: all)
  std::uint64_t seed = 1;          ///< of the sampled futures
  double min_spread = 1.0 / 16, max_spread = 16;
  int iterations = 16;             ///< bisection steps in log s
  MetricPoint point = MetricPoint::Centre;
};

struct SpreadCalibration {
  double spread = 1;
  double level = 0.9;
  double coverage_drawn = 0;  ///< share of true points inside the region at spread 1 (as drawn)
  double coverage = 0;        ///< the same at `spread`
  std::int64_t windows = 0;
  int samples = 0;
  /// {"spread", "level", "coverage_drawn", "coverage", "windows", "samples"}.
  nlohmann::json to_json() const;
};

/// The spread of `model` (a sampling model: FutureModel::stochastic()) that makes the region of
/// options.level hold that share of `windows`' true future points at the last step. The model's
/// own spread is ignored while measuring and left as it was. InputError when `windows` is empty;
/// std::invalid_argument for a model that does not sample or bad options. The result is at
/// min_spread or max_spread when the coverage does not reach the level within them.
SpreadCalibration calibrate_spread(FutureModel& model, const WindowBatch& windows,
                                   const SpreadCalibrationOptions& options = {});

}  // namespace fvl

#pragma once
// Metrics of K sampled futures per window, so a sampling model compares with the literature on
// multimodal trajectory prediction (BiTraP, Yao et al. 2021; Trajectron++, Salzmann et al. 2020):
// samples [K, B, delta, 4] and the true future [B, delta, 4], boxes cx, cy, w, h in pixels. Every
// figure is measured at the point of the box that FDE and ADE use (metrics.hpp: the centre by
// default, the top-left corner with MetricPoint::TopLeft), p_k,i = c(Yhat^k_{t0+i}):
//
//   minADE@K  = min_k mean_i || p_k,i - p_i ||          best of the first K samples, per window
//   minFDE@K  = min_k || p_k,delta - p_delta ||         (each minimum on its own, as BiTraP does)
//   meanADE, meanFDE: the same averaged over the samples instead of minimised (what one sample
//              drawn at random costs; compare with a deterministic model's ADE / FDE)
//   KDE-NLL   = - mean over windows and steps i of max(log f_i(p_i), -20)
//      f_i: a Gaussian kernel density estimate of the window's samples p_1..N,i (all N drawn:
//      BiTraP draws 2,000) with Scott's bandwidth, as scipy.stats.gaussian_kde: the kernel
//      covariance is the samples' covariance (divided by N - 1) times N^(-1/3) (Scott's factor
//      N^(-1/(d+4)), squared, d = 2). The log density is clipped at -20 (BiTraP's and
//      Trajectron++'s protocol), so one wild miss does not dominate the mean; nats, pixels^-2.
//   coverage(p, i) = the share of windows whose true point p_i lies in the predicted
//      highest-density region of probability p at step i: { y : f_i(y) >= f_p }, where f_p is
//      the (1 - p) quantile of f_i at the samples themselves (Hyndman 1996, "Computing and
//      graphing highest density regions", The American Statistician 50(2): the density
//      quantile method). Calibrated: coverage(p, i) = p at every level p; above: too wide.
//
// A zero or degenerate spread (K copies of one prediction; samples on a line) would make the
// kernel covariance singular, where scipy fails: a floor of min_bandwidth_px^2 on its diagonal
// keeps the density finite, so a deterministic model's region is a dot (coverage 0 unless it is
// exact) and its NLL the clip value, never NaN.

#include <cstddef>
#include <cstdint>
#include <vector>

#include <torch/types.h>

#include "fvl/eval/metrics.hpp"

namespace fvl {

struct SampleMetricOptions {
  /// Samples of the best-of figures: the first best_of of the K given (0: all). The samples are
  /// independent, so the first K of a larger draw are a draw of K.
  int best_of = 0;
  /// Nominal probabilities of the highest-density regions (each in (0, 1)).
  std::vector<double> levels = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95};
  /// The density quantile f_p is taken over f_i at the first hdr_points samples (0: all): with
  /// 2,000 samples, all of them would cost 2,000^2 kernel evaluations per window and step.
  int hdr_points = 200;
  double log_density_floor = -20;  ///< BiTraP's clip of the log density
  double min_bandwidth_px = 1e-3;  ///< the kernel's smallest standard deviation per axis
  MetricPoint point = MetricPoint::Centre;
};

/// Per-window figures of K samples.
struct SampleWindowMetrics {
  int samples = 0;  ///< N, all samples (the KDE's)
  int best_of = 0;  ///< K of the best-of figures
  std::vector<double> levels;
  std::vector<double> min_ade, min_fde, mean_ade, mean_fde;  ///< one per window, pixels
  /// [window][i]: the clipped log density of the true point at t0+1+i; empty when samples < 2
  /// (one sample has no spread to estimate a density from). A window's own vector is empty when
  /// its density was not measured (evaluate.hpp: SampleOptions::kde_windows).
  std::vector<std::vector<double>> log_density;
  /// inside[(window * delta + i) * levels.size() + l]: the true point at t0+1+i lies in the
  /// region of levels[l]; empty when samples < 2; 0 for a window without a density.
  std::vector<std::uint8_t> inside;
  std::size_t size() const { return min_fde.size(); }
  bool has_density() const { return !log_density.empty(); }
};

/// Figures of `samples` [K, B, delta, 4] against `truth` [B, delta, 4] (boxes in pixels);
/// InputError on other shapes, non-finite values or bad options.
SampleWindowMetrics compute_sample_metrics(const torch::Tensor& samples, const torch::Tensor& truth,
                                           const SampleMetricOptions& options = {});

/// Means over the windows selected by `mask` (all when empty); NaN when none is selected, and
/// for the density figures when the metrics have none.
struct SampleSummary {
  int samples = 0, best_of = 0;
  std::size_t count = 0;          ///< windows of the best-of figures
  std::size_t density_count = 0;  ///< windows of KDE-NLL and the coverage (those with a density)
  double min_ade = 0, min_fde = 0, mean_ade = 0, mean_fde = 0;
  double kde_nll = 0;
  std::vector<double> step_nll;               ///< KDE-NLL per horizon step
  std::vector<double> levels;
  std::vector<std::vector<double>> coverage;  ///< [level][i]: share of true points inside
  /// coverage at the level nearest `level` (within 1e-9; NaN for a level not measured) and step
  /// i (0-based; negative: from the end, -1 the last).
  double coverage_at(double level, int step) const;
};
SampleSummary summarize(const SampleWindowMetrics& m, const std::vector<bool>& mask = {});

}  // namespace fvl

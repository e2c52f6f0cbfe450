#pragma once
// The paper's Table II: every model on the same test windows, split into easy and challenging
// cases by the ConstAccel baseline: a window is easy when ConstAccel's FDE on it is below the
// mean ConstAccel FDE over the test set, challenging otherwise. FDE and ADE are measured at the
// box centres, or at the top-left corners as the authors' code did (MetricPoint, metrics.hpp);
// the easy / challenging split then uses ConstAccel's FDE at the same point.
//
// A learned model's figures depend on its training seed, so a row may hold several runs of one
// model (one checkpoint per seed): each cell is then the mean over the runs with the sample
// standard deviation beside it, and compare_fde() gives a paired bootstrap interval of the FDE
// difference between two rows that accounts for both the test windows and the seeds.
//
// Many futures (SampleOptions::best_of > 0, `fvl eval --samples K`): every row also gets the
// figures of multimodal.hpp on the same windows and cases: a stochastic model (Predictor::
// stochastic()) draws max(K, kde_samples) futures per window from a generator seeded with
// SampleOptions::seed (the same draw for every run of it); a deterministic model is its one
// prediction, so its best-of is its ADE / FDE and it has no density (best-of-1, no KDE-NLL, no
// regions). With more test windows than SampleOptions::kde_windows, the KDE-NLL and the regions
// are measured on a seeded random sample of that many windows (the same for every model and run)
// and the best-of figures on all of them from K futures each: the KDE's thousands of futures per
// window are most of an evaluation's work (a hidden-512 CVAE on 34,456 windows: about 1.8 hours
// a row on 2 cores with all of them, 4 minutes with 1,000).

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "fvl/data/window.hpp"
#include "fvl/eval/metrics.hpp"
#include "fvl/eval/multimodal.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

/// The figures of a row's sampled futures (multimodal.hpp) on the cases of Table II: the mean over
/// the runs, and the sample standard deviation over them (zero for one run).
struct SampledResult {
  SampleSummary easy, challenging, all;
  SampleSummary easy_std, challenging_std, all_std;
  std::vector<SampledResult> runs;  ///< one per run when there are several
};

struct ModelResult {
  std::string model;
  MetricSummary easy, challenging, all;  ///< the mean over the runs (per figure and horizon step)
  /// Sample standard deviation over the runs of fde, ade, fiou and the step curves; zero for one run.
  MetricSummary easy_std, challenging_std, all_std;
  std::vector<ModelResult> runs;         ///< one per run when there are several (their own rows)
  std::vector<std::vector<double>> run_fde;  ///< [run][window]: FDE of every test window, pixels
  std::optional<SampledResult> sampled;      ///< with SampleOptions::best_of > 0
};

/// Several runs of one model (e.g. one checkpoint per training seed) as one row.
struct ModelRuns {
  std::string name;              ///< the row's name (Predictor::name() of the runs when empty)
  std::vector<Predictor*> runs;  ///< at least one
};

/// Whether and how evaluate() draws many futures per window (the header comment).
struct SampleOptions {
  int best_of = 0;         ///< K of minADE@K / minFDE@K; 0: no sampled figures
  int kde_samples = 2000;  ///< futures per window for KDE-NLL and the regions (BiTraP's 2,000); at least K are drawn
  std::uint64_t seed = 1;  ///< of the generator of every stochastic run
  /// At most this many windows, drawn with `seed`, for KDE-NLL and the regions (0: all windows).
  std::int64_t kde_windows = 0;
  SampleMetricOptions metrics;  ///< levels and the rest; its best_of and point are set by evaluate()
  /// Most futures decoded at once (windows x samples), to bound the memory of a chunk.
  std::int64_t max_batch = 65536;
};

/// FDE of `model` minus FDE of `reference` (rows of one table), pixels, on one case of Table II.
struct FdeComparison {
  std::string model, reference, which;  ///< which: "all", "easy" or "challenging"
  std::size_t windows = 0, groups = 0;
  double difference = 0;                ///< mean over the windows of the run-averaged difference
  double lower = 0, upper = 0;          ///< 95% percentile interval of the bootstrap
  int replicates = 0;
  /// The interval lies below zero: `model` has the lower FDE beyond the spread of windows and seeds.
  bool model_better() const { return upper < 0; }
  bool reference_better() const { return lower > 0; }
  nlohmann::json to_json() const;
};

struct EvaluationTable {
  std::string dataset;            ///< what was evaluated (path, split)
  WindowSpec spec;
  MetricPoint point = MetricPoint::Centre;  ///< where FDE and ADE are measured
  std::size_t windows = 0;
  double easy_threshold = 0;      ///< mean ConstAccel FDE, pixels
  std::size_t easy_count = 0, challenging_count = 0;
  std::vector<ModelResult> rows;
  std::vector<bool> easy;                  ///< per window: an easy case
  std::vector<FdeComparison> comparisons;  ///< added by the caller (compare_fde), printed below the table
  SampleOptions sampling;                  ///< what the rows' sampled figures were measured with

  /// The row of a model by name, or nullptr.
  const ModelResult* row(const std::string& model) const;
  /// The layout of Table II: rows = models; Easy / Challenging / All, each FDE / ADE / FIOU
  /// (mean +- std over the runs of rows with several); then the comparisons; then, when sampled,
  /// the table of sampled futures: per model and case minADE@K, minFDE@K, the mean FDE of one
  /// sample, KDE-NLL and the coverage of the 50% and 90% regions at the last step.
  std::string format_text() const;
  /// Whether any row has sampled figures with densities (a stochastic model).
  bool has_densities() const;
  nlohmann::json to_json() const;
};

/// Which windows are easy: ConstAccel FDE (at `point`) < its mean over `batch`. Returns the mask
/// and threshold.
std::vector<bool> easy_mask(const WindowBatch& batch, int future, double* threshold = nullptr,
                            MetricPoint point = MetricPoint::Centre);

/// Runs each predictor on the batch (in chunks of `chunk` windows) and tabulates.
EvaluationTable evaluate(const std::vector<Predictor*>& models, const WindowBatch& batch,
                         const WindowSpec& spec, const std::string& dataset,
                         MetricPoint point = MetricPoint::Centre, std::int64_t chunk = 4096);
/// The same with rows of several runs each, and sampled futures when `sampling.best_of` > 0.
EvaluationTable evaluate(const std::vector<ModelRuns>& models, const WindowBatch& batch, const WindowSpec& spec,
                         const std::string& dataset, MetricPoint point = MetricPoint::Centre,
                         std::int64_t chunk = 4096, const SampleOptions& sampling = {});

/// The sampled figures of one predictor on `batch`: K = sampling.best_of; a stochastic predictor
/// draws max(K, kde_samples) futures per window (in chunks of at most sampling.max_batch
/// futures), a deterministic one is its prediction alone. With sampling.kde_windows below the
/// batch size, only the windows of kde_window_sample() get the KDE's futures and a density; the
/// others K futures each. `progress` hears the futures decoded, chunk by chunk.
SampleWindowMetrics sample_metrics(Predictor& model, const WindowBatch& batch, int future, const SampleOptions& sampling,
                                   MetricPoint point = MetricPoint::Centre,
                                   const std::function<void(std::int64_t)>& progress = {});

/// The windows (sorted indices into a batch of `windows`) whose density sample_metrics()
/// measures: all of them, or a random `sampling.kde_windows` of them drawn with sampling.seed.
std::vector<std::int64_t> kde_window_sample(std::int64_t windows, const SampleOptions& sampling);

/// Futures sample_metrics() decodes for a predictor on a batch of `windows` (the progress unit).
std::int64_t sampled_futures(bool stochastic, std::int64_t windows, const SampleOptions& sampling);

/// How far one learned model's boxes move when its matrix products run in bf16 instead of fp32:
/// the same checkpoint on the same windows.
struct PrecisionDifference {
  std::string model;
  std::size_t windows = 0;
  bool bf16_ran = false;     ///< false: no AVX512-BF16 here, both runs were fp32
  double max_px = 0;         ///< the largest difference of any box coordinate (cx, cy, w, h) at any step
  double mean_px = 0;        ///< mean absolute difference over windows, steps and coordinates
  double max_centre_px = 0;  ///< the largest distance between the two predicted box centres
  double fde_fp32 = 0, fde_bf16 = 0, ade_fp32 = 0, ade_bf16 = 0;  ///< All, centre point
  nlohmann::json to_json() const;
};

/// Predicts `batch` with `model` in fp32, then in bf16 (Predictor::set_precision), in chunks of
/// `chunk` windows; leaves the model at `after`.
PrecisionDifference precision_difference(Predictor& model, const WindowBatch& batch, int future,
                                         kernels::Precision after, std::int64_t chunk = 4096);

/// Paired bootstrap of the FDE difference. Windows are resampled by `group` (the track each window
/// was cut from: overlapping windows of one track are not independent), all windows of a drawn
/// group together, and in each replicate one run of each model is drawn at random, so the
/// interval covers both the choice of test tracks and the training seed. `group` has one entry
/// per window; `mask` selects the windows (all when empty). Seeded: the same inputs give the same
/// interval.
FdeComparison compare_fde(const ModelResult& model, const ModelResult& reference, const std::vector<int>& group,
                          const std::vector<bool>& mask = {}, int replicates = 2000, std::uint64_t seed = 1);

}  // namespace fvl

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

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "fvl/data/window.hpp"
#include "fvl/eval/metrics.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

struct ModelResult {
  std::string model;
  MetricSummary easy, challenging, all;  ///< the mean over the runs (per figure and horizon step)
  /// Sample standard deviation over the runs of fde, ade, fiou and the step curves; zero for one run.
  MetricSummary easy_std, challenging_std, all_std;
  std::vector<ModelResult> runs;         ///< one per run when there are several (their own rows)
  std::vector<std::vector<double>> run_fde;  ///< [run][window]: FDE of every test window, pixels
};

/// Several runs of one model (e.g. one checkpoint per training seed) as one row.
struct ModelRuns {
  std::string name;              ///< the row's name (Predictor::name() of the runs when empty)
  std::vector<Predictor*> runs;  ///< at least one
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

  /// The row of a model by name, or nullptr.
  const ModelResult* row(const std::string& model) const;
  /// The layout of Table II: rows = models; Easy / Challenging / All, each FDE / ADE / FIOU
  /// (mean +- std over the runs of rows with several); then the comparisons.
  std::string format_text() const;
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
/// The same with rows of several runs each.
EvaluationTable evaluate(const std::vector<ModelRuns>& models, const WindowBatch& batch, const WindowSpec& spec,
                         const std::string& dataset, MetricPoint point = MetricPoint::Centre,
                         std::int64_t chunk = 4096);

/// Paired bootstrap of the FDE difference. Windows are resampled by `group` (the track each window
/// was cut from: overlapping windows of one track are not independent), all windows of a drawn
/// group together, and in each replicate one run of each model is drawn at random, so the
/// interval covers both the choice of test tracks and the training seed. `group` has one entry
/// per window; `mask` selects the windows (all when empty). Seeded: the same inputs give the same
/// interval.
FdeComparison compare_fde(const ModelResult& model, const ModelResult& reference, const std::vector<int>& group,
                          const std::vector<bool>& mask = {}, int replicates = 2000, std::uint64_t seed = 1);

}  // namespace fvl

#pragma once
// The paper's Table II: every model on the same test windows, split into easy and challenging
// cases by the ConstAccel baseline: a window is easy when ConstAccel's FDE on it is below the
// mean ConstAccel FDE over the test set, challenging otherwise.

#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "fvl/data/window.hpp"
#include "fvl/eval/metrics.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

struct ModelResult {
  std::string model;
  MetricSummary easy, challenging, all;
};

struct EvaluationTable {
  std::string dataset;            ///< what was evaluated (path, split)
  WindowSpec spec;
  std::size_t windows = 0;
  double easy_threshold = 0;      ///< mean ConstAccel FDE, pixels
  std::size_t easy_count = 0, challenging_count = 0;
  std::vector<ModelResult> rows;

  /// The layout of Table II: rows = models; Easy / Challenging / All, each FDE / ADE / FIOU.
  std::string format_text() const;
  nlohmann::json to_json() const;
};

/// Which windows are easy: ConstAccel FDE < its mean over `batch`. Returns the mask and threshold.
std::vector<bool> easy_mask(const WindowBatch& batch, int future, double* threshold = nullptr);

/// Runs each predictor on the batch (in chunks of `chunk` windows) and tabulates.
EvaluationTable evaluate(const std::vector<Predictor*>& models, const WindowBatch& batch,
                         const WindowSpec& spec, const std::string& dataset, std::int64_t chunk = 4096);

}  // namespace fvl

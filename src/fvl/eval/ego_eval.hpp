#pragma once
// The ego-motion predictor's error table of `fvl eval`: per predictor (the learned model, several
// runs of it as one row, and the baselines constant velocity and zero motion), the error of the
// predicted E against the recorded one at 0.5 s and 1 s ahead (the nearest frame, at most
// delta): the yaw error in degrees (wrapped) and the position error in metres (the distance of
// the predicted and recorded [x, z]), each the mean and the 90th percentile over the samples
// (one per video time step, data/ego_windows.hpp). Rows of several runs: mean ± sample standard
// deviation over the runs of each figure.

#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "fvl/data/ego_windows.hpp"
#include "fvl/models/ego_model.hpp"

namespace fvl {

struct EgoErrors {
  double yaw_mean_deg = 0, yaw_p90_deg = 0, pos_mean_m = 0, pos_p90_m = 0;
};

struct EgoRow {
  std::string name;
  int runs = 1;
  std::vector<EgoErrors> at, at_std;  ///< per horizon: the mean over the runs, and their std
};

struct EgoEvalTable {
  std::string dataset;
  std::size_t samples = 0;
  std::vector<int> steps;         ///< the horizons in frames
  std::vector<double> seconds;    ///< and in seconds
  std::vector<EgoRow> rows;

  std::string format_text() const;
  nlohmann::json to_json() const;
};

/// One row of runs of one predictor.
struct EgoRuns {
  std::string name;                   ///< the row's name (the first run's when empty)
  std::vector<EgoPredictor*> runs;    ///< at least one
};

/// The errors of each row on `samples`, at 0.5 s and 1 s (frames rounded at samples.fps, clamped
/// to 1 .. delta; one horizon when both round alike).
EgoEvalTable evaluate_ego(const std::vector<EgoRuns>& rows, const EgoWindows& samples, const std::string& dataset);

/// The per-sample errors of predicted E [N, delta, 3] against `truth` at step `step` (1-based).
EgoErrors ego_errors(const torch::Tensor& predicted, const torch::Tensor& truth, int step);

}  // namespace fvl

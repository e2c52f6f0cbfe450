#pragma once
// Training the future ego-motion predictor (models/ego_model.hpp): `fvl train --model ego`.
// Samples are the video time steps with tau past and delta future poses (data/ego_windows.hpp);
// the validation split is whole train videos (choose_validation_videos, as for the box models).
// Adam, mini-batches of a seeded permutation, the mean over samples and steps of the Euclidean
// norm of the [yaw, x, z] error with yaw and position each divided by the constant-velocity
// baseline's RMS error on the training samples (ego_loss_scale): the model learns a correction to
// that baseline, and each part weighs by how much there is to correct. A fixed exchange rate
// (1 m = 0.1 rad) made a 1 deg yaw error weigh as 0.17 m, a small share of the loss, and the
// trained yaw depended on the seed (demo world, 3 seeds, yaw error at 1 s: 0.39 +- 0.11 deg with
// it, 0.37 +- 0.03 with this scale; constant velocity 0.77; docs/RESULTS.md). The epoch with the lowest
// validation loss (the same scale) is kept.
//
// The run folder's loop is the box models' (train/run.hpp: train_in_folder): the output lock,
// the refusal of a folder holding a run, resume from last.pt (bit for bit: model, Adam, the
// shuffle and torch's generators, the history), Ctrl-C after a whole epoch.
//
//   DIR/config.json  the run's settings and data (format "fvl-train-ego-run")
//   DIR/best.pt      the model of the best validation epoch: an fvl checkpoint, model kind "ego"
//   DIR/last.pt      the state after the latest epoch (model kind "ego" too): resumes the run
//   DIR/loss.csv     epoch,train_loss,val_loss,val_yaw_1s_deg,val_pos_1s_m,seconds

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fvl/data/ego_windows.hpp"
#include "fvl/data/track.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/ego_model.hpp"
#include "fvl/train/run.hpp"

namespace fvl {

struct EgoTrainOptions {
  int epochs = 30;
  int batch = 64;
  double lr = 0.001;
  std::uint64_t seed = 0;
  double val_fraction = 0.15;
  int stride = 1;     ///< frames between samples of a video
  bool flip = false;  ///< add the mirror image of every training sample (yaw and z negated)

  nlohmann::json to_json() const;
  static EgoTrainOptions from_json(const nlohmann::json& j, const std::string& where);
};

/// Everything an ego-motion predictor's run is made of; its config.json.
struct EgoRunConfig {
  std::string data;  ///< the data path (absolute)
  nlohmann::json data_filter = nlohmann::json::object();  ///< loader settings (KITTI classes, ...), as given
  EgoConfig model;
  EgoTrainOptions train;

  nlohmann::json to_json() const;
  static EgoRunConfig from_json(const nlohmann::json& j, const std::string& where);
};

/// Whether DIR/config.json is an ego-motion predictor's run (format "fvl-train-ego-run").
bool is_ego_run_folder(const std::filesystem::path& dir);
/// Reads DIR/config.json of an ego-motion predictor's run.
EgoRunConfig read_ego_run_config(const std::filesystem::path& dir);

struct EgoTrainingData {
  EgoWindows train, val;
  std::vector<std::string> train_videos, val_videos;
};

/// The Train side of `set`'s split, as samples, divided by video. `where` prefixes errors (no
/// train video with ego poses, no sample).
EgoTrainingData prepare_ego_training_data(const TrackSet& set, const EgoConfig& config, const EgoTrainOptions& options,
                                          const std::string& where);

/// The loss's divisor per channel of the normalised E (models/inputs.hpp): [s_yaw, s_pos, s_pos],
/// s_yaw the RMS over samples and steps of the constant-velocity baseline's yaw error, s_pos that of
/// its position error (x and z together, so position stays Euclidean); at least 1e-3 each, so a
/// set of straight drives at one speed (no baseline error) does not divide by zero.
torch::Tensor ego_loss_scale(const EgoWindows& samples);

/// The training loss (header comment) of predicted (normalised) and true (raw) E, [B, delta, 3],
/// with `scale` from ego_loss_scale.
torch::Tensor ego_loss(const torch::Tensor& predicted_normalised, const torch::Tensor& target_raw,
                       const torch::Tensor& scale);

struct EgoEpoch {
  int epoch = 0;
  double train_loss = 0, val_loss = 0;
  double val_yaw_deg = 0, val_pos_m = 0;  ///< mean errors at the last step (delta frames ahead)
  double seconds = 0;

  nlohmann::json to_json() const;
  static EgoEpoch from_json(const nlohmann::json& j, const std::string& where);
};

struct EgoRunResult {
  std::vector<EgoEpoch> history;
  int best_epoch = 0;
  int resumed_from = 0;  ///< epoch the run continued from (0: a fresh run)
  std::shared_ptr<EgoModel> best;
};

/// Trains in `dir`, or continues the run there (control.resume), by the run folder's loop
/// (train/run.hpp: train_in_folder; data-parallel is not offered, control.collective must be
/// null). Seeds torch with config.train.seed before building the model.
EgoRunResult train_ego_run(const std::filesystem::path& dir, const EgoRunConfig& config, const EgoTrainingData& data,
                           const RunControl& control);

}  // namespace fvl

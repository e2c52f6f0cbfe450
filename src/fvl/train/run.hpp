#pragma once
// A training run: the data it learns from and the folder it writes (`fvl train --out DIR`).
//
//   DIR/config.json  the run's settings and data (written when the run starts)
//   DIR/last.pt      the state after the latest epoch: resumes the run (written every epoch)
//   DIR/best.pt      the model of the best validation epoch: what `fvl eval --checkpoints` loads
//   DIR/loss.csv     epoch,train_rmse,val_rmse,val_ade_px,val_fde_px,seconds
//   DIR/loss.png     train and validation RMSE per epoch; DIR/val_error.png ADE and FDE
//
// Every file is written atomically. last.pt is the commit point of an epoch: best.pt is written
// before it, so a run killed between the two redoes that epoch on resume and rewrites the same
// best.pt. That loop (train_in_folder) is the one of every model family: the box models' Trainer
// and the ego-motion predictor's (train/ego_train.hpp) are EpochTrainers (train/trainer.hpp).
//
// Validation split: whole TRAIN videos holding about --val-fraction of the training windows
// (by video, never by window, so no vehicle is seen on both sides; seeded), carved out for model
// selection; the test videos stay untouched for Table II.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fvl/data/track.hpp"
#include "fvl/data/window.hpp"
#include "fvl/models/ego_source.hpp"
#include "fvl/models/model.hpp"
#include "fvl/train/distributed.hpp"
#include "fvl/train/trainer.hpp"

namespace fvl {

struct TrainDataOptions {
  WindowSpec spec;
  double val_fraction = 0.15;    ///< share of the training windows held out (whole videos) for model selection
  std::int64_t max_windows = 0;  ///< cap on training (and on validation) windows, seeded sample; 0 = all
  bool flip = false;             ///< add mirrored copies of the training windows (augmentation)
  /// Where the E of RNN-ED-XE/XOE comes from (models/ego_source.hpp): planned (the recorded
  /// future poses), predicted (the ego-motion predictor `ego_model`, an absolute path, from the
  /// past poses; applied before flipping) or none (zeros). Recorded in config.json unless planned.
  EgoSource ego = EgoSource::Planned;
  std::string ego_model;

  nlohmann::json to_json() const;
  static TrainDataOptions from_json(const nlohmann::json& j, const std::string& where);
};

struct TrainingData {
  WindowBatch train, val;
  std::vector<std::string> train_videos, val_videos;
  std::int64_t train_windows = 0, val_windows = 0;  ///< before flipping
  std::string fingerprint;  ///< checksum of the tensors: a resumed run must see the same data

  nlohmann::json summary() const;
};

/// The Train side of `set`'s split, divided by video into training and validation windows.
/// `where` (the data path) prefixes errors: no train videos, no windows.
TrainingData prepare_training_data(const TrackSet& set, const TrainDataOptions& options, std::uint64_t seed,
                                   const std::string& where);

/// The videos held out for validation, given the video of every training window: whole videos in
/// a seeded random order, each taken while the held-out windows stay within 1.5 x `fraction` of
/// all windows, until they reach `fraction`; at least one video (the smallest, if none fits) and at most n - 1 when fraction > 0
/// and there are n >= 2 videos; none otherwise. Returned sorted.
std::vector<std::string> choose_validation_videos(const std::vector<std::string>& window_videos, double fraction,
                                                  std::uint64_t seed);

/// The windows mirrored left-right: cx -> W - cx; flow cells mirrored by column with u negated;
/// ego-motion yaw and z negated (x forward stays, z right flips).
WindowBatch flip_horizontal(const WindowBatch& batch);

/// Throws InputError (at `where`) when the model needs flow or ego-motion the batch lacks.
void check_model_inputs(const ModelConfig& config, const WindowBatch& batch, const std::string& where);

/// Everything a run is made of; config.json.
struct RunConfig {
  std::string data;  ///< the --data path (absolute)
  nlohmann::json data_filter = nlohmann::json::object();  ///< loader settings (KITTI classes, ...), as given
  ModelConfig model;
  TrainOptions train;
  TrainDataOptions data_options;
  /// Fine-tuning: a checkpoint (or run folder: its best.pt) of the same model whose weights a fresh
  /// run starts from instead of random ones (absolute path; empty: none). Adam starts afresh.
  std::string init;

  nlohmann::json to_json() const;
  static RunConfig from_json(const nlohmann::json& j, const std::string& where);
};

/// DIR/config.json as JSON, whichever model family's run it is (no file, not JSON: InputError).
nlohmann::json read_run_json(const std::filesystem::path& dir);
/// Reads DIR/config.json of a box model's run.
RunConfig read_run_config(const std::filesystem::path& dir);

using ModelFactory = std::function<std::shared_ptr<FutureModel>(const ModelConfig&)>;

struct RunResult {
  int epochs = 0;        ///< completed epochs
  int resumed_from = 0;  ///< epoch the run continued from (0: a fresh run)
  int best_epoch = 0;
  EpochStats best;
  std::shared_ptr<FutureModel> model;  ///< the model after the last epoch
  /// Data-parallel runs: the gradient all-reduces of this session (train/distributed.hpp).
  double all_reduce_seconds = 0;
  std::int64_t all_reduce_steps = 0;
  std::size_t gradient_buckets = 0, gradient_bytes = 0;
};

struct RunControl {
  bool resume = false;     ///< continue DIR/last.pt
  bool overwrite = false;  ///< start over in a folder that holds a run
  /// Stop after this many epochs of this session (0 = none): for tests of a killed run.
  int stop_after = 0;
  /// Train data-parallel over these ranks (null: alone). Every rank calls train_run with the same
  /// configuration and data; only rank 0 writes the folder (config.json, checkpoints, loss
  /// curves); a resumed run restores DIR/last.pt on every rank, so DIR must be readable by all
  /// (a shared folder when the ranks are on several machines).
  std::shared_ptr<Collective> collective;
};

struct FolderRun {
  int epochs = 0;        ///< completed epochs
  int resumed_from = 0;  ///< epoch the run continued from (0: a fresh run)
};

/// The loop of a run folder, for every EpochTrainer: holds DIR's lock (rank 0 of a data-parallel
/// run; only it writes); a fresh run refuses a folder holding a run (last.pt or best.pt) unless
/// control.overwrite, then removes `files`; a resumed run restores DIR/last.pt, which must hold
/// `record` but for the epochs (which may grow), then calls `check_resumed`; writes
/// DIR/config.json (`record`); then trains epochs until trainer.epochs() or control.stop_after,
/// each followed by best.pt (when it improved), last.pt and the curves. A stop request (Ctrl-C)
/// ends with Stopped saying which whole epoch last.pt holds.
FolderRun train_in_folder(const std::filesystem::path& dir, const nlohmann::json& record,
                          std::span<const char* const> files, const RunControl& control, EpochTrainer& trainer,
                          const std::function<void()>& check_resumed = {});

/// Trains in `dir`, or continues the run there. A fresh run refuses a folder that holds one
/// (unless overwrite); a resumed run must have the same configuration (except epochs, which may
/// grow) and the same data. Seeds torch with config.train.seed before building the model; a fresh
/// run with config.init then loads that checkpoint's weights (another model is an InputError
/// naming the file).
RunResult train_run(const std::filesystem::path& dir, const RunConfig& config, const TrainingData& data,
                    const RunControl& control, const ModelFactory& factory = make_model);

/// A sampling model's run, once trained: the spread of its futures about its best guess
/// (CvaeSettings::spread) written into DIR/best.pt, `spread` itself when > 0, else chosen on
/// `val` (the run's held-out windows) so that the 90% region holds 90% of their true futures 1 s
/// ahead (eval/calibration.hpp), the futures drawn with `seed` at `precision`. best.pt's header
/// then has "calibration": what was chosen and the coverage before and after (returned too;
/// {"spread", "given": true} for a given spread). Holds DIR's lock while it writes.
nlohmann::json set_run_spread(const std::filesystem::path& dir, const WindowBatch& val, double spread,
                              kernels::Precision precision, std::uint64_t seed);

}  // namespace fvl

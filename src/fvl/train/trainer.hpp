#pragma once
// The training loop of the paper (Implementation details): Adam, fixed learning rate 0.0005,
// batch 64, 40 epochs, the best epoch on a validation split kept. The loss is the model's
// (FutureModel::training_loss; the paper models' losses are in models/loss.hpp).
//
// All windows are one precomputed WindowBatch; each epoch draws a permutation from a seeded
// std::mt19937_64 and takes consecutive mini-batches of it, so nothing is done per sample.
// Everything a run depends on (model and Adam state incl. step counts, epoch, the shuffle RNG
// and torch's CPU generator, best-so-far and the loss history) is saved by save_state(), so a
// killed run resumed from its last checkpoint ends bit for bit where an uninterrupted run ends
// (same machine, same thread count).
//
// Data-parallel (distribute(), train/distributed.hpp): every rank holds the same model and draws
// the same permutation; a step takes the next batch x world_size windows of it, rank r every
// world_size-th from the r-th (torch's DistributedSampler order), so the ranks together see
// exactly the mini-batch one process with batch x world_size would. The ranks add their windows'
// loss sums (one small all-reduce), each backpropagates its own sum scaled by the objective's
// derivative at the global mean (models/loss.hpp), the gradients are summed over the ranks in buckets, and
// every rank applies the same Adam step: the model follows the single-process run with the
// larger batch up to float summation order. --batch is per rank, so the effective batch is
// batch x world_size; Adam's steps do not grow with the batch, so keep --lr for the same
// effective batch (e.g. 2 ranks of --batch 32 = 1 process of --batch 64), and raise it with
// care (the linear scaling rule is for SGD) when the effective batch grows. Batch-norm layers
// (Conv1D) normalise with each rank's own batch statistics, as DistributedDataParallel without
// SyncBatchNorm does; their running statistics are averaged over the ranks every step (weighted
// by windows), so every rank holds the same model. Validation: each rank takes every
// world_size-th validation window, and the sums are reduced.

#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/data/window.hpp"
#include "fvl/models/loss.hpp"
#include "fvl/models/model.hpp"
#include "fvl/train/distributed.hpp"
#include "fvl/train/jitter.hpp"

namespace fvl {


/// The mini-batches [begin, end) of an epoch of `n` samples taken `step` at a time. A last one of
/// less than half a step joins the one before, so batch normalisation (Conv1D) never sees a batch
/// of one and no step gives a handful of samples the weight of a whole batch.
std::vector<std::pair<std::int64_t, std::int64_t>> mini_batches(std::int64_t n, std::int64_t step);

/// Which validation figure picks the best epoch.
enum class Selection { Rmse, Ade, Fde };
Selection parse_selection(const std::string& s, const std::string& where);
std::string to_string(Selection s);

struct TrainOptions {
  int epochs = 40;
  int batch = 64;
  double lr = 0.0005;
  std::uint64_t seed = 0;
  Selection select = Selection::Rmse;  ///< validation figure that picks the best epoch
  Loss loss = Loss::Euclidean;
  /// The operands of the model's matrix products (FutureModel::set_precision): bf16 trains with
  /// fp32 master weights, gradients and Adam state, as mixed precision does. Recorded only when
  /// bf16 (runs without the entry trained in fp32).
  kernels::Precision precision = kernels::Precision::Fp32;
  /// Detector-like noise on the observed past boxes of the training windows, drawn afresh every
  /// epoch (train/jitter.hpp; validation windows stay as they are). Recorded only when enabled.
  BoxJitter jitter;
  std::int64_t eval_chunk = 4096;      ///< windows per forward pass in validation

  nlohmann::json to_json() const;
  static TrainOptions from_json(const nlohmann::json& j, const std::string& where);
};

/// One line of the loss curve. Validation figures are NaN when there is no validation split.
struct EpochStats {
  int epoch = 0;  ///< 1-based
  /// RMSE over the epoch's mini-batches (whatever the loss, so curves of both compare)
  double train_rmse = std::numeric_limits<double>::quiet_NaN();
  double val_rmse = std::numeric_limits<double>::quiet_NaN();    ///< normalised offsets
  double val_ade_px = std::numeric_limits<double>::quiet_NaN();
  double val_fde_px = std::numeric_limits<double>::quiet_NaN();
  double seconds = 0;  ///< wall time of the epoch (training and validation)

  nlohmann::json to_json() const;
  static EpochStats from_json(const nlohmann::json& j, const std::string& where);
};

/// Validation figures of a model on a batch.
struct Validation {
  double rmse = std::numeric_limits<double>::quiet_NaN();
  double ade_px = std::numeric_limits<double>::quiet_NaN();
  double fde_px = std::numeric_limits<double>::quiet_NaN();
};

/// RMSE of normalised offsets, ADE and FDE in pixels of `model` on `batch`, in chunks of `chunk`
/// windows, without gradients, in eval mode (restores the module's training flag).
Validation validate(FutureModel& model, const WindowBatch& batch, std::int64_t chunk = 4096);
/// The same over the ranks of `comm`: each rank evaluates every world_size-th window of `batch`
/// from its rank, and the sums are all-reduced; every rank gets the figures of the whole batch.
Validation validate_sharded(FutureModel& model, const WindowBatch& batch, Collective& comm, std::int64_t chunk = 4096);

struct CheckpointFile;

/// What the run folder's loop (train/run.hpp: train_in_folder) trains, epoch by epoch: the box
/// models' Trainer below and the ego-motion predictor's (train/ego_train.hpp). The loop owns the
/// folder (its lock, resume, Ctrl-C, which file is written when); a trainer its epochs and state.
class EpochTrainer {
 public:
  virtual ~EpochTrainer() = default;
  /// One epoch. Before each step it honours a stop request (core/stop.hpp: throws Stopped) and
  /// passes the kill point "train step" (the tests' SIGKILL).
  virtual void train_epoch() = 0;
  /// Completed epochs, and the epochs the run is to have.
  virtual int epoch() const = 0;
  virtual int epochs() const = 0;
  /// The number of epochs may change between sessions (extend a finished run); nothing else.
  virtual void set_epochs(int epochs) = 0;
  /// Whether the last train_epoch() gave a new best.
  virtual bool improved() const = 0;
  /// The resumable state (last.pt) and the best model (best.pt), with `record` (the run's
  /// config.json) in the header. Atomic.
  virtual void save_state(const std::filesystem::path& file, const nlohmann::json& record) const = 0;
  virtual void save_model(const std::filesystem::path& file, const nlohmann::json& record) const = 0;
  /// Restores save_state()'s file; another setting of the trainer's own is an InputError naming
  /// the file. Returns the record the file holds.
  virtual nlohmann::json restore_state(const std::filesystem::path& file) = 0;
  /// The loss curve files of the history so far into `dir`. Atomic per file.
  virtual void write_curves(const std::filesystem::path& dir) const = 0;
  /// Data-parallel over `comm`'s ranks from now on (null or one rank: alone). By default a trainer
  /// trains alone only.
  virtual void distribute(std::shared_ptr<Collective> comm);
};

/// The optimiser's state and torch's CPU generator as a checkpoint's training state, and back
/// (corrupt: an InputError naming `where`): what both trainers' last.pt hold beside the model.
torch::serialize::OutputArchive training_state(torch::optim::Optimizer& optimizer);
void restore_training_state(CheckpointFile& file, torch::optim::Optimizer& optimizer, const std::string& where);
/// An InputError at `where` when a resumed run's setting `what` was `then` and is asked as `now`.
void check_resumed_setting(const std::string& where, const std::string& what, const std::string& then,
                           const std::string& now);
/// A shuffle generator's state as text, and back (corrupt: an InputError naming `where`).
std::string rng_text(const std::mt19937_64& rng);
std::mt19937_64 rng_from_text(const std::string& text, const std::string& where);

/// What every training state holds beside the weights and the optimiser: the shuffle generator,
/// the epoch, the best epoch and one history entry per epoch.
template <class Epoch>
struct TrainingProgress {
  std::mt19937_64 rng;
  int epoch = 0;
  int best_epoch = 0;
  std::vector<Epoch> history;
};
/// Reads a TrainingProgress from a state's header, each history entry by `read_epoch(json,
/// where)`, and checks the parts against each other (corrupt: an InputError naming `where`).
template <class Epoch, class ReadEpoch>
TrainingProgress<Epoch> read_training_progress(const nlohmann::json& header, const std::string& where,
                                               ReadEpoch read_epoch) {
  TrainingProgress<Epoch> p;
  try {
    p.rng = rng_from_text(header.at("shuffle_rng").get<std::string>(), where + ":shuffle_rng");
    p.epoch = header.at("epoch").get<int>();
    p.best_epoch = header.at("best_epoch").get<int>();
    for (const auto& e : header.at("history")) p.history.push_back(read_epoch(e, where + ":history"));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(where, std::string("corrupt training state: ") + e.what());
  }
  if (static_cast<int>(p.history.size()) != p.epoch || p.best_epoch < 0 || p.best_epoch > p.epoch)
    throw InputError(where, "corrupt training state: the loss history does not match the epoch");
  return p;
}

class Trainer : public EpochTrainer {
 public:
  /// `train` must not be empty; `val` may be (then the last epoch is the best). Seeds the shuffle
  /// RNG from options.seed; the model's initial weights are the caller's (seed torch before
  /// make_model for reproducible runs).
  Trainer(std::shared_ptr<FutureModel> model, TrainOptions options, WindowBatch train, WindowBatch val);

  /// One pass over the training windows in shuffled mini-batches, then validation. Reports its
  /// progress (core/progress.hpp: windows done, the running loss). Returns the epoch's line of the loss curve.
  EpochStats run_epoch();
  void train_epoch() override { run_epoch(); }

  /// Completed epochs.
  int epoch() const override { return epoch_; }
  int epochs() const override { return options_.epochs; }
  bool finished() const { return epoch_ >= options_.epochs; }
  /// Whether the last run_epoch() gave a new best.
  bool improved() const override { return improved_; }
  /// 0 before the first epoch.
  int best_epoch() const { return best_epoch_; }
  const EpochStats* best() const;
  const std::vector<EpochStats>& history() const { return history_; }

  const TrainOptions& options() const { return options_; }
  /// The number of epochs may change between sessions (extend a finished run); nothing else.
  void set_epochs(int epochs) override { options_.epochs = epochs; }
  FutureModel& model() { return *model_; }
  const std::shared_ptr<FutureModel>& model_ptr() const { return model_; }

  /// Writes a checkpoint that resumes training: model, Adam, epoch, RNGs, best-so-far and
  /// history, plus `extra` (the run's configuration) under "run". Atomic.
  void save_state(const std::filesystem::path& file, const nlohmann::json& extra = {}) const override;
  /// Writes the model alone (the best-model file), with the epoch's figures. Atomic.
  void save_model(const std::filesystem::path& file, const nlohmann::json& extra = {}) const override;
  /// Restores everything save_state() wrote. The checkpoint must hold this trainer's model
  /// configuration and batch/lr/seed; a mismatch is an InputError naming the file. Returns the
  /// file's "run" entry.
  nlohmann::json restore_state(const std::filesystem::path& file) override;
  /// loss.csv, loss.png and val_error.png (write_loss_curve), titled with the model's name.
  void write_curves(const std::filesystem::path& dir) const override;

  /// The shuffle of the next epoch (exposed for tests).
  torch::Tensor next_permutation();
  /// The training windows of epoch `epoch` (1-based) and their targets: the windows as given, or,
  /// with options.jitter, their past boxes perturbed and the targets taken from the perturbed
  /// X_t0 (the future boxes untouched). Exposed for tests.
  std::pair<WindowBatch, torch::Tensor> epoch_windows(int epoch) const;

  /// Trains data-parallel over `comm`'s ranks from now on (header comment): the model's
  /// parameters and buffers are broadcast from rank 0, so the replicas start equal. Every rank
  /// must call it, after restore_state() when resuming.
  void distribute(std::shared_ptr<Collective> comm) override;
  const Collective* collective() const { return comm_.get(); }
  /// Time spent in the gradient all-reduces and their number, since distribute().
  double all_reduce_seconds() const { return all_reduce_seconds_; }
  std::int64_t all_reduce_steps() const { return all_reduce_steps_; }
  /// The gradient buckets (0 when not distributed) and their bytes.
  std::size_t gradient_buckets() const { return buckets_ ? buckets_->buckets() : 0; }
  std::size_t gradient_bytes() const { return buckets_ ? buckets_->bytes() : 0; }

 private:
  /// One data-parallel step on the windows perm[begin, end) of all ranks of `windows` (targets
  /// `targets`); returns the loss and the mean squared error of those windows.
  std::pair<double, double> distributed_step(const WindowBatch& windows, const torch::Tensor& targets,
                                             const torch::Tensor& perm, std::int64_t begin, std::int64_t end);
  nlohmann::json state_header() const;
  double selection_value(const EpochStats& s) const;

  std::shared_ptr<FutureModel> model_;
  TrainOptions options_;
  WindowBatch train_, val_;
  torch::Tensor train_targets_;  // target_offsets(train_), computed once
  std::unique_ptr<torch::optim::Adam> optimizer_;  // a FusedAdam (adam.hpp)
  std::mt19937_64 rng_;
  int epoch_ = 0, best_epoch_ = 0;
  bool improved_ = false;
  std::vector<EpochStats> history_;
  std::shared_ptr<Collective> comm_;
  std::unique_ptr<GradientBuckets> buckets_;
  double all_reduce_seconds_ = 0;
  std::int64_t all_reduce_steps_ = 0;
};

/// The figures of the loss curve as CSV: epoch,train_rmse,val_rmse,val_ade_px,val_fde_px,seconds.
std::string loss_curve_csv(const std::vector<EpochStats>& history);

/// Writes loss.csv and loss.png (train and validation RMSE per epoch, the best epoch marked) and
/// val_error.png (validation ADE and FDE in pixels) into `dir`. Atomic per file.
void write_loss_curve(const std::filesystem::path& dir, const std::vector<EpochStats>& history,
                      const std::string& title, int best_epoch = 0);

}  // namespace fvl

#include "fvl/train/trainer.hpp"

#include <cmath>
#include <sstream>

#include <ATen/CPUGeneratorImpl.h>
#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/random.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/plot/plot.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/eval/metrics.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/models/precision.hpp"
#include "fvl/train/adam.hpp"

namespace fvl {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// JSON has no NaN: store null, read null back as NaN.
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
double num(const json& j, const char* key) {
  const auto it = j.find(key);
  return it == j.end() || it->is_null() ? kNaN : it->get<double>();
}

std::string fmt_num(double v, const char* spec) {
  return std::isfinite(v) ? fmt::format(fmt::runtime(spec), v) : std::string("n/a");
}
}  // namespace

Selection parse_selection(const std::string& s, const std::string& where) {
  if (s == "rmse" || s == "val_rmse") return Selection::Rmse;
  if (s == "ade" || s == "val_ade") return Selection::Ade;
  if (s == "fde" || s == "val_fde") return Selection::Fde;
  throw InputError(where, "unknown selection '" + s + "' (expected rmse, ade or fde)");
}

std::string to_string(Selection s) {
  switch (s) {
    case Selection::Rmse: return "rmse";
    case Selection::Ade: return "ade";
    case Selection::Fde: return "fde";
  }
  return "rmse";
}

json TrainOptions::to_json() const {
  json j = {{"epochs", epochs}, {"batch", batch},
            {"lr", lr},         {"seed", seed},
            {"select", fvl::to_string(select)}, {"loss", fvl::to_string(loss)}};
  // Only when bf16: fp32 runs keep the records (and the resume checks) of the runs before it.
  if (precision != kernels::Precision::Fp32) j["precision"] = kernels::to_string(precision);
  if (jitter.enabled()) j["jitter"] = jitter.to_json();  // likewise: runs without it as before
  return j;
}

TrainOptions TrainOptions::from_json(const json& j, const std::string& where) {
  TrainOptions o;
  try {
    o.epochs = j.at("epochs").get<int>();
    o.batch = j.at("batch").get<int>();
    o.lr = j.at("lr").get<double>();
    o.seed = j.at("seed").get<std::uint64_t>();
    o.select = parse_selection(j.value("select", "rmse"), where + ":select");
    o.loss = parse_loss(j.value("loss", "rmse"), where + ":loss");  // runs before the loss setting used the RMSE
    o.precision = parse_precision(j.value("precision", "fp32"), where + ":precision");
    if (j.contains("jitter")) o.jitter = BoxJitter::from_json(j.at("jitter"), where + ":jitter");
  } catch (const json::exception& e) {
    throw InputError(where, std::string("bad training options: ") + e.what());
  }
  return o;
}

json EpochStats::to_json() const {
  return {{"epoch", epoch},         {"train_rmse", num(train_rmse)}, {"val_rmse", num(val_rmse)},
          {"val_ade_px", num(val_ade_px)}, {"val_fde_px", num(val_fde_px)}, {"seconds", seconds}};
}

EpochStats EpochStats::from_json(const json& j, const std::string& where) {
  EpochStats s;
  try {
    s.epoch = j.at("epoch").get<int>();
    s.train_rmse = num(j, "train_rmse");
    s.val_rmse = num(j, "val_rmse");
    s.val_ade_px = num(j, "val_ade_px");
    s.val_fde_px = num(j, "val_fde_px");
    s.seconds = j.value("seconds", 0.0);
  } catch (const json::exception& e) {
    throw InputError(where, std::string("bad loss history entry: ") + e.what());
  }
  return s;
}

Validation validate(FutureModel& model, const WindowBatch& batch, std::int64_t chunk) {
  Validation v;
  const std::int64_t n = batch.size();
  if (n == 0) return v;
  torch::NoGradGuard no_grad;
  const bool was_training = model.is_training();
  model.eval();
  double squared = 0;
  std::vector<torch::Tensor> boxes;
  for (std::int64_t begin = 0; begin < n; begin += chunk) {
    const WindowBatch part = batch.slice(begin, std::min(n, begin + chunk));
    const torch::Tensor offsets = model.forward(part);
    squared += (offsets - target_offsets(part)).square().sum().item<double>();
    boxes.push_back(offsets_to_boxes(offsets, part));
  }
  model.train(was_training);
  const auto& cfg = model.config();
  v.rmse = std::sqrt(squared / static_cast<double>(n * cfg.future * 4));
  const MetricSummary s = summarize(compute_metrics(torch::cat(boxes), batch.future_boxes));
  v.ade_px = s.ade;
  v.fde_px = s.fde;
  return v;
}

Validation validate_sharded(FutureModel& model, const WindowBatch& batch, Collective& comm, std::int64_t chunk) {
  const std::int64_t n = batch.size();
  Validation v;
  if (n == 0) return v;
  torch::NoGradGuard no_grad;
  const bool was_training = model.is_training();
  model.eval();
  // Squared error, sums of the windows' ADE and FDE, windows: summed over the ranks.
  double squared = 0, ade = 0, fde = 0, count = 0;
  const torch::Tensor mine = torch::arange(comm.rank(), n, comm.world_size(), torch::kLong);
  for (std::int64_t begin = 0; begin < mine.numel(); begin += chunk) {
    const WindowBatch part = batch.select(mine.slice(0, begin, std::min(mine.numel(), begin + chunk)));
    const torch::Tensor offsets = model.forward(part);
    const WindowMetrics m = compute_metrics(offsets_to_boxes(offsets, part), part.future_boxes);
    for (std::size_t i = 0; i < m.size(); ++i) ade += m.ade[i], fde += m.fde[i];
    squared += (offsets - target_offsets(part)).square().sum().item<double>();
    count += static_cast<double>(m.size());
  }
  model.train(was_training);
  const torch::Tensor sums = torch::tensor(std::vector<double>{squared, ade, fde, count}, torch::kDouble);
  std::vector<torch::Tensor> all{sums};
  comm.all_reduce_sum(all, "the all-reduce of the validation figures");
  const auto& cfg = model.config();
  count = sums[3].item<double>();
  v.rmse = std::sqrt(sums[0].item<double>() / (count * cfg.future * 4));
  v.ade_px = sums[1].item<double>() / count;
  v.fde_px = sums[2].item<double>() / count;
  return v;
}

Trainer::Trainer(std::shared_ptr<FutureModel> model, TrainOptions options, WindowBatch train, WindowBatch val)
    : model_(std::move(model)), options_(options), train_(std::move(train)), val_(std::move(val)),
      rng_(options.seed) {
  if (!model_) throw std::invalid_argument("Trainer: no model");
  if (train_.size() == 0) throw std::invalid_argument("Trainer: no training windows");
  if (options_.batch < 1 || options_.epochs < 0 || !(options_.lr > 0))
    throw std::invalid_argument("Trainer: batch must be >= 1, epochs >= 0 and lr > 0");
  options_.jitter.check("the box jitter");
  train_targets_ = target_offsets(train_);
  model_->set_precision(options_.precision);
  optimizer_ = std::make_unique<FusedAdam>(model_->parameters(), torch::optim::AdamOptions(options_.lr));
}

const EpochStats* Trainer::best() const {
  return best_epoch_ > 0 ? &history_.at(static_cast<std::size_t>(best_epoch_ - 1)) : nullptr;
}

torch::Tensor Trainer::next_permutation() {
  const std::int64_t n = train_.size();
  torch::Tensor perm = torch::arange(n, torch::kLong);
  auto* p = perm.data_ptr<std::int64_t>();
  portable_shuffle(p, p + n, rng_);
  return perm;
}

std::pair<WindowBatch, torch::Tensor> Trainer::epoch_windows(int epoch) const {
  if (!options_.jitter.enabled()) return {train_, train_targets_};
  WindowBatch noisy = train_;
  noisy.past_boxes = jitter_boxes(train_.past_boxes, options_.jitter, epoch);
  // Offsets from the perturbed last box, as a prediction adds them to the tracker's last box.
  torch::Tensor targets = target_offsets(noisy);
  return {std::move(noisy), std::move(targets)};
}

double Trainer::selection_value(const EpochStats& s) const {
  switch (options_.select) {
    case Selection::Rmse: return s.val_rmse;
    case Selection::Ade: return s.val_ade_px;
    case Selection::Fde: return s.val_fde_px;
  }
  return s.val_rmse;
}

void Trainer::distribute(std::shared_ptr<Collective> comm) {
  comm_ = std::move(comm);
  if (!comm_ || comm_->world_size() < 2) {
    comm_.reset();
    return;
  }
  std::vector<torch::Tensor> state = model_->parameters();
  for (const auto& b : model_->buffers()) state.push_back(b);
  {
    torch::NoGradGuard no_grad;
    comm_->broadcast(state, 0, "the broadcast of rank 0's model");
  }
  buckets_ = std::make_unique<GradientBuckets>(model_->parameters(), model_->buffers());
}

std::pair<double, double> Trainer::distributed_step(const WindowBatch& windows, const torch::Tensor& targets,
                                                    const torch::Tensor& perm, std::int64_t begin, std::int64_t end) {
  const int world = comm_->world_size(), rank = comm_->rank();
  const std::int64_t m = end - begin;
  const torch::Tensor index = begin + rank < end ? perm.slice(0, begin + rank, end, world) : torch::empty({0}, torch::kLong);
  const std::int64_t mine = index.numel();
  // The squared error (the epoch's RMSE) runs over the m x delta x 4 terms of all ranks' windows.
  const double terms = 4.0 * static_cast<double>(m) * model_->config().future;
  optimizer_->zero_grad();  // zeros, not cleared: every rank's buckets reduce defined gradients
  WindowLoss l;
  torch::Tensor target;
  double sum = 0;  // this rank's sum of per-window losses
  if (mine > 0) {
    target = targets.index_select(0, index);
    l = model_->training_loss(windows.select(index), target, options_.loss);
    sum = l.per_window.detach().sum().item<double>();
  }
  // The objective is a function of the mean over all ranks' windows: the sums first, then each
  // rank's part of the chain rule, d objective = objective'(mean) d(sum_rank) / m.
  // A rank without windows this step (m < world size) learns the objective's form from the others.
  std::vector<torch::Tensor> total{torch::tensor({sum, mine > 0 && l.root ? 1.0 : 0.0}, torch::kDouble)};
  comm_->all_reduce_sum(total, "the all-reduce of the loss");
  const auto reduced = total[0].accessor<double, 1>();
  const torch::Tensor mean = torch::full({}, reduced[0] / static_cast<double>(m), torch::kDouble).requires_grad_();
  const torch::Tensor value = objective_of_mean(mean, reduced[1] > 0);
  value.backward();
  const double slope = mean.grad().item<double>();
  std::vector<double> extra{0.0};  // this rank's squared error sum
  if (mine > 0) {
    (l.per_window.sum() * (slope / static_cast<double>(m))).backward();
    extra[0] = (l.offsets.detach() - target).square().sum().item<double>();
  }
  all_reduce_seconds_ += buckets_->all_reduce(*comm_, 1.0, static_cast<double>(mine) / static_cast<double>(m), extra);
  ++all_reduce_steps_;
  optimizer_->step();
  return {value.item<double>(), extra[0] / terms};
}

std::vector<std::pair<std::int64_t, std::int64_t>> mini_batches(std::int64_t n, std::int64_t step) {
  if (step < 1) throw std::invalid_argument("mini_batches: the step must be positive");
  std::vector<std::pair<std::int64_t, std::int64_t>> out;
  for (std::int64_t begin = 0; begin < n; begin += step) out.emplace_back(begin, std::min(n, begin + step));
  if (out.size() > 1 && 2 * (out.back().second - out.back().first) < step) {
    out[out.size() - 2].second = n;
    out.pop_back();
  }
  return out;
}

EpochStats Trainer::run_epoch() {
  const std::int64_t n = train_.size();
  EpochStats stats;
  stats.epoch = epoch_ + 1;
  const torch::Tensor perm = next_permutation();
  const auto [windows, targets] = epoch_windows(stats.epoch);
  Progress bar(fmt::format("epoch {}/{}", stats.epoch, options_.epochs), n, "samples");
  model_->train();
  double squared = 0;  // sum over batches of loss^2 * batch size: the epoch's RMSE at the end
  // A step takes batch windows per rank (header comment).
  const std::int64_t step = static_cast<std::int64_t>(options_.batch) * (comm_ ? comm_->world_size() : 1);
  for (const auto& [begin, end] : mini_batches(n, step)) {
    throw_if_stop_requested(fmt::format("epoch {} was at window {} of {}", stats.epoch, begin, n));
    kill_point("train step");
    if (comm_) {
      const auto [l, m] = distributed_step(windows, targets, perm, begin, end);
      if (!std::isfinite(l))
        throw std::runtime_error(fmt::format("training diverged in epoch {} (loss {}); try a lower learning rate `lr`", stats.epoch, l));
      squared += m * static_cast<double>(end - begin);
      bar.advance(end - begin, fmt::format("loss {:.4f}", std::sqrt(squared / static_cast<double>(end))));
      continue;
    }
    const torch::Tensor index = perm.slice(0, begin, end);
    const WindowBatch mini = windows.select(index);
    const torch::Tensor target = targets.index_select(0, index);
    clear_gradients(model_->parameters());
    const WindowLoss terms = model_->training_loss(mini, target, options_.loss);
    const torch::Tensor loss = objective(terms);
    const torch::Tensor mse = (terms.offsets.detach() - target).square().mean();
    loss.backward();
    optimizer_->step();
    const double l = loss.item<double>(), m = mse.item<double>();
    if (!std::isfinite(l))
      throw std::runtime_error(fmt::format("training diverged in epoch {} (loss {}); try a lower learning rate `lr`", stats.epoch, l));
    squared += m * static_cast<double>(end - begin);
    bar.advance(end - begin, fmt::format("loss {:.4f}", std::sqrt(squared / static_cast<double>(end))));
  }
  stats.train_rmse = std::sqrt(squared / static_cast<double>(n));
  const Validation v = comm_ ? validate_sharded(*model_, val_, *comm_, options_.eval_chunk)
                             : validate(*model_, val_, options_.eval_chunk);
  stats.val_rmse = v.rmse;
  stats.val_ade_px = v.ade_px;
  stats.val_fde_px = v.fde_px;
  stats.seconds = bar.elapsed_seconds();

  // Without validation figures the latest epoch is the best.
  const double value = selection_value(stats);
  const EpochStats* prev = best();
  improved_ = !prev || !std::isfinite(value) || value < selection_value(*prev);
  epoch_ = stats.epoch;
  history_.push_back(stats);
  if (improved_) best_epoch_ = epoch_;
  bar.finish(fmt::format("loss {:.4f} | val {} ADE {} FDE {} px{}", stats.train_rmse, fmt_num(v.rmse, "{:.4f}"),
                         fmt_num(v.ade_px, "{:.1f}"), fmt_num(v.fde_px, "{:.1f}"), improved_ ? " (best)" : ""));
  return stats;
}

json Trainer::state_header() const {
  json history = json::array();
  for (const auto& s : history_) history.push_back(s.to_json());
  return {{"epoch", epoch_}, {"best_epoch", best_epoch_}, {"train", options_.to_json()},
          {"history", history}, {"shuffle_rng", rng_text(rng_)}};
}

void EpochTrainer::distribute(std::shared_ptr<Collective> comm) {
  if (comm && comm->world_size() > 1) throw std::invalid_argument("this model trains in one process only");
}

torch::serialize::OutputArchive training_state(torch::optim::Optimizer& optimizer) {
  torch::serialize::OutputArchive training;
  torch::serialize::OutputArchive optimizer_archive;
  optimizer.save(optimizer_archive);
  training.write("optimizer", optimizer_archive);
  auto generator = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(generator.mutex());
  training.write("torch_rng", generator.get_state());
  return training;
}

void restore_training_state(CheckpointFile& ck, torch::optim::Optimizer& optimizer, const std::string& where) {
  if (!ck.has_training_state) throw InputError(where, "corrupt training state: the file holds no optimizer state");
  try {
    torch::serialize::InputArchive optimizer_archive;
    ck.training_state.read("optimizer", optimizer_archive);
    optimizer.load(optimizer_archive);
    torch::Tensor rng_state;
    ck.training_state.read("torch_rng", rng_state);
    auto generator = at::detail::getDefaultCPUGenerator();
    std::lock_guard<std::mutex> lock(generator.mutex());
    generator.set_state(rng_state);
  } catch (const c10::Error& e) {
    throw InputError(where, std::string("corrupt training state: ") + e.what_without_backtrace());
  }
}

void check_resumed_setting(const std::string& where, const std::string& what, const std::string& then,
                           const std::string& now) {
  if (then != now)
    throw InputError(where, fmt::format("the run was trained with {} {}, but {} was asked; a resumed run keeps its "
                                        "settings",
                                        what, then, now));
}

std::string rng_text(const std::mt19937_64& rng) {
  std::ostringstream s;
  s << rng;
  return s.str();
}

std::mt19937_64 rng_from_text(const std::string& text, const std::string& where) {
  std::mt19937_64 rng;
  std::istringstream s(text);
  s >> rng;
  if (!s) throw InputError(where, "corrupt shuffle state");
  return rng;
}

void Trainer::save_state(const fs::path& file, const json& extra) const {
  json header = state_header();
  header["kind"] = "state";
  if (!extra.is_null()) header["run"] = extra;
  torch::serialize::OutputArchive training = training_state(*optimizer_);
  write_checkpoint(file, std::move(header), *model_, &training);
}

void Trainer::write_curves(const fs::path& dir) const {
  write_loss_curve(dir, history_, model_->config().display_name(), best_epoch_);
}

void Trainer::save_model(const fs::path& file, const json& extra) const {
  json header;
  header["kind"] = "model";
  header["epoch"] = epoch_;
  if (!history_.empty()) header["stats"] = history_.back().to_json();
  header["train"] = options_.to_json();
  if (!extra.is_null()) header["run"] = extra;
  write_checkpoint(file, std::move(header), *model_);
}

json Trainer::restore_state(const fs::path& file) {
  CheckpointFile ck = read_checkpoint(file);
  const std::string where = file.string();
  if (ck.header.value("kind", "") != "state")
    throw InputError(where, "holds a model only, not a training state (resume from the run's last.pt)");
  load_model_state(*model_, ck);
  const TrainOptions saved = TrainOptions::from_json(ck.header.at("train"), where + ":train");
  const auto differs = [&](const std::string& what, const std::string& then, const std::string& now) {
    check_resumed_setting(where, what, then, now);
  };
  differs(setting("batch"), std::to_string(saved.batch), std::to_string(options_.batch));
  differs(setting("lr"), fmt::format("{}", saved.lr), fmt::format("{}", options_.lr));
  differs(setting("seed"), std::to_string(saved.seed), std::to_string(options_.seed));
  differs(setting("select"), to_string(saved.select), to_string(options_.select));
  differs(setting("loss"), to_string(saved.loss), to_string(options_.loss));
  differs(setting("precision"), kernels::to_string(saved.precision), kernels::to_string(options_.precision));
  const auto jitter_text = [](const BoxJitter& j) { return j.enabled() ? j.to_json().dump() : std::string("none"); };
  differs(setting("jitter"), jitter_text(saved.jitter), jitter_text(options_.jitter));

  restore_training_state(ck, *optimizer_, where);
  auto progress = read_training_progress<EpochStats>(ck.header, where, EpochStats::from_json);
  rng_ = progress.rng;
  epoch_ = progress.epoch;
  best_epoch_ = progress.best_epoch;
  history_ = std::move(progress.history);
  improved_ = false;
  return ck.header.value("run", json());
}

std::string loss_curve_csv(const std::vector<EpochStats>& history) {
  std::string out = "epoch,train_rmse,val_rmse,val_ade_px,val_fde_px,seconds\n";
  const auto f = [](double v) { return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string("nan"); };
  for (const auto& s : history)
    out += fmt::format("{},{},{},{},{},{:.2f}\n", s.epoch, f(s.train_rmse), f(s.val_rmse), f(s.val_ade_px),
                       f(s.val_fde_px), s.seconds);
  return out;
}

void write_loss_curve(const fs::path& dir, const std::vector<EpochStats>& history, const std::string& title,
                      int best_epoch) {
  write_file_atomic(dir / "loss.csv", loss_curve_csv(history));
  std::vector<double> epochs, train, val, ade, fde;
  for (const auto& s : history) {
    epochs.push_back(s.epoch);
    train.push_back(s.train_rmse);
    val.push_back(s.val_rmse);
    ade.push_back(s.val_ade_px);
    fde.push_back(s.val_fde_px);
  }
  plot::Figure loss(title + ": loss", "epoch", "RMSE of normalised offsets");
  loss.line("train", epochs, train, std::nullopt, true).line("validation", epochs, val, std::nullopt, true);
  if (best_epoch > 0 && best_epoch <= static_cast<int>(history.size())) {
    const EpochStats& b = history[static_cast<std::size_t>(best_epoch - 1)];
    const double y = std::isfinite(b.val_rmse) ? b.val_rmse : b.train_rmse;
    loss.line(fmt::format("best (epoch {})", best_epoch), {double(best_epoch)}, {y}, plot::palette(3), true);
  }
  loss.save(dir / "loss.png");
  plot::Figure error(title + ": validation error", "epoch", "pixels");
  error.line("ADE", epochs, ade, std::nullopt, true).line("FDE", epochs, fde, std::nullopt, true);
  error.save(dir / "val_error.png");
}

}  // namespace fvl

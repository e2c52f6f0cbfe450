#include "fvl/train/ego_train.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/random.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/train/trainer.hpp"

namespace fvl {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
constexpr const char* kEgoRunFormat = "fvl-train-ego-run";

// JSON has no infinity or NaN: null, read back as infinity (no best yet) or NaN.
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
double num(const json& j, const char* key, double missing) {
  const auto it = j.find(key);
  return it == j.end() || it->is_null() ? missing : it->get<double>();
}
}  // namespace

json EgoTrainOptions::to_json() const {
  return {{"epochs", epochs}, {"batch", batch},   {"lr", lr},         {"seed", seed},
          {"val_fraction", val_fraction}, {"stride", stride}, {"flip", flip}};
}

EgoTrainOptions EgoTrainOptions::from_json(const json& j, const std::string& where) {
  EgoTrainOptions o;
  try {
    o.epochs = j.at("epochs").get<int>();
    o.batch = j.at("batch").get<int>();
    o.lr = j.at("lr").get<double>();
    o.seed = j.at("seed").get<std::uint64_t>();
    o.val_fraction = j.at("val_fraction").get<double>();
    o.stride = j.at("stride").get<int>();
    o.flip = j.at("flip").get<bool>();
  } catch (const json::exception& e) {
    throw InputError(where, std::string("bad training options: ") + e.what());
  }
  return o;
}

json EgoRunConfig::to_json() const {
  return {{"format", kEgoRunFormat}, {"version", 1},           {"data", data},
          {"data_filter", data_filter}, {"model", model.to_json()}, {"train", train.to_json()}};
}

EgoRunConfig EgoRunConfig::from_json(const json& j, const std::string& where) {
  if (!j.is_object() || j.value("format", "") != kEgoRunFormat)
    throw InputError(where, fmt::format("not an ego-motion predictor's training run configuration (format is not \"{}\")",
                                        kEgoRunFormat));
  EgoRunConfig c;
  try {
    c.data = j.at("data").get<std::string>();
    c.data_filter = j.value("data_filter", json::object());
    c.model = EgoConfig::from_json(j.at("model"), where + ":model");
    c.train = EgoTrainOptions::from_json(j.at("train"), where + ":train");
  } catch (const json::exception& e) {
    throw InputError(where, std::string("bad run configuration: ") + e.what());
  }
  return c;
}


bool is_ego_run_folder(const fs::path& dir) {
  const json j = read_run_json(dir);
  return j.is_object() && j.value("format", "") == kEgoRunFormat;
}

EgoRunConfig read_ego_run_config(const fs::path& dir) {
  return EgoRunConfig::from_json(read_run_json(dir), (dir / "config.json").string());
}

json EgoEpoch::to_json() const {
  return {{"epoch", epoch},           {"train_loss", num(train_loss)}, {"val_loss", num(val_loss)},
          {"val_yaw_last_deg", num(val_yaw_deg)}, {"val_pos_last_m", num(val_pos_m)}, {"seconds", seconds}};
}

EgoEpoch EgoEpoch::from_json(const json& j, const std::string& where) {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  EgoEpoch e;
  try {
    e.epoch = j.at("epoch").get<int>();
    e.train_loss = num(j, "train_loss", nan);
    e.val_loss = num(j, "val_loss", nan);
    e.val_yaw_deg = num(j, "val_yaw_last_deg", nan);
    e.val_pos_m = num(j, "val_pos_last_m", nan);
    e.seconds = j.value("seconds", 0.0);
  } catch (const json::exception& x) {
    throw InputError(where, std::string("bad loss history entry: ") + x.what());
  }
  return e;
}

EgoTrainingData prepare_ego_training_data(const TrackSet& set, const EgoConfig& config, const EgoTrainOptions& options,
                                          const std::string& where) {
  const TrackSet train_side = set.subset(Split::Train);
  const EgoWindows all = make_ego_windows(train_side, WindowSpec{config.horizon(), options.stride});
  if (all.size() == 0)
    throw InputError(where, fmt::format("no video on the train side has the camera car's poses at {} past + {} future "
                                        "consecutive frames (the ego-motion predictor learns from ego poses: KITTI "
                                        "with oxts, a track store with ego_motion)",
                                        config.past, config.future));
  EgoTrainingData d;
  d.val_videos = choose_validation_videos(all.videos, options.val_fraction, options.seed);
  d.val = all.of_videos(d.val_videos, true);
  d.train = all.of_videos(d.val_videos, false);
  for (const auto& v : d.train.videos)
    if (d.train_videos.empty() || d.train_videos.back() != v) d.train_videos.push_back(v);
  if (options.flip) {
    // Mirrored left-right: yaw and z change sign (x forward stays).
    const auto m = torch::tensor({-1.0f, 1.0f, -1.0f});
    d.train.past = torch::cat({d.train.past, d.train.past * m});
    d.train.future = torch::cat({d.train.future, d.train.future * m});
    const auto videos = d.train.videos;
    const auto frames = d.train.frames;
    d.train.videos.insert(d.train.videos.end(), videos.begin(), videos.end());
    d.train.frames.insert(d.train.frames.end(), frames.begin(), frames.end());
  }
  return d;
}

torch::Tensor ego_loss_scale(const EgoWindows& samples) {
  if (samples.size() == 0) throw std::invalid_argument("ego_loss_scale: no samples");
  const auto future = static_cast<int>(samples.future.size(1));
  const auto e = model_inputs::normalise_ego(constant_velocity_ego(samples.past, future)) -
                 model_inputs::normalise_ego(samples.future);
  const auto yaw = torch::atan2(torch::sin(e.select(2, 0)), torch::cos(e.select(2, 0)));
  const double s_yaw = std::max(1e-3, std::sqrt(yaw.square().mean().item<double>()));
  const double s_pos = std::max(1e-3, std::sqrt(e.slice(2, 1, 3).square().sum(2).mean().item<double>()));
  return torch::tensor({static_cast<float>(s_yaw), static_cast<float>(s_pos), static_cast<float>(s_pos)});
}

torch::Tensor ego_loss(const torch::Tensor& predicted_normalised, const torch::Tensor& target_raw,
                       const torch::Tensor& scale) {
  return ((predicted_normalised - model_inputs::normalise_ego(target_raw)) / scale).norm(2, -1).mean();
}

namespace {

struct Figures {
  double loss = 0, yaw_deg = 0, pos_m = 0;
};

Figures evaluate_on(EgoModel& model, const EgoWindows& w, const torch::Tensor& scale) {
  Figures f;
  if (w.size() == 0) return f;
  torch::NoGradGuard no_grad;
  const bool was_training = model.is_training();
  model.eval();
  const auto pn = model.forward_normalised(w.past);
  f.loss = ego_loss(pn, w.future, scale).item<double>();
  const auto m = static_cast<float>(model_inputs::kEgoMetres);
  const auto p = pn * torch::tensor({1.0f, m, m});
  const auto last = p.select(1, -1) - w.future.select(1, -1);
  const auto dyaw = torch::atan2(torch::sin(last.select(1, 0)), torch::cos(last.select(1, 0)));
  f.yaw_deg = dyaw.abs().mean().item<double>() * 180.0 / std::numbers::pi;
  f.pos_m = torch::sqrt(last.select(1, 1).square() + last.select(1, 2).square()).mean().item<double>();
  model.train(was_training);
  return f;
}

std::string loss_csv(const std::vector<EgoEpoch>& history) {
  std::string s = "epoch,train_loss,val_loss,val_yaw_last_deg,val_pos_last_m,seconds\n";
  for (const auto& e : history)
    s += fmt::format("{},{:.6f},{:.6f},{:.4f},{:.4f},{:.2f}\n", e.epoch, e.train_loss, e.val_loss, e.val_yaw_deg,
                     e.val_pos_m, e.seconds);
  return s;
}

class EgoTrainer : public EpochTrainer {
 public:
  EgoTrainer(const EgoRunConfig& config, const EgoTrainingData& data)
      : config_(config), data_(data), scale_(ego_loss_scale(data.train)), rng_(config.train.seed) {
    torch::manual_seed(config.train.seed);
    model_ = std::make_shared<EgoModel>(config.model);
    adam_ = std::make_unique<torch::optim::Adam>(model_->parameters(), torch::optim::AdamOptions(config.train.lr));
  }

  void train_epoch() override {
    const int epoch = epoch_ + 1;
    const std::int64_t n = data_.train.size();
    Progress bar(fmt::format("epoch {}/{}", epoch, epochs()), n, "samples");
    model_->train();
    // A seeded permutation (torch's generator is seeded too, but this keeps the order independent of it).
    std::vector<std::int64_t> order(static_cast<std::size_t>(n));
    for (std::int64_t i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
    portable_shuffle(order.begin(), order.end(), rng_);
    const auto perm = torch::tensor(order, torch::kLong);
    double sum = 0;
    std::int64_t batches = 0;
    for (const auto& [begin, end] : mini_batches(n, config_.train.batch)) {
      throw_if_stop_requested(fmt::format("epoch {} was at sample {} of {}", epoch, begin, n));
      kill_point("train step");
      const auto idx = perm.slice(0, begin, end);
      const auto loss = ego_loss(model_->forward_normalised(data_.train.past.index_select(0, idx)),
                                 data_.train.future.index_select(0, idx), scale_);
      adam_->zero_grad();
      loss.backward();
      adam_->step();
      sum += loss.item<double>();
      ++batches;
      bar.advance(end - begin, fmt::format("loss {:.4f}", sum / static_cast<double>(batches)));
    }
    EgoEpoch e;
    e.epoch = epoch;
    e.train_loss = sum / static_cast<double>(std::max<std::int64_t>(1, batches));
    const Figures v = evaluate_on(*model_, data_.val.size() ? data_.val : data_.train, scale_);
    e.val_loss = data_.val.size() ? v.loss : std::numeric_limits<double>::quiet_NaN();
    e.val_yaw_deg = v.yaw_deg;
    e.val_pos_m = v.pos_m;
    e.seconds = bar.elapsed_seconds();
    // Without validation samples the training loss picks the best epoch.
    const double selected = data_.val.size() ? v.loss : e.train_loss;
    improved_ = selected < best_value_;
    if (improved_) {
      best_value_ = selected;
      best_epoch_ = epoch;
    }
    epoch_ = epoch;
    history_.push_back(e);
    bar.finish(fmt::format("loss {:.4f} | val loss {:.4f}, {:.2f} deg / {:.2f} m at +{}{}", e.train_loss, selected,
                           e.val_yaw_deg, e.val_pos_m, config_.model.future, improved_ ? " (best)" : ""));
  }

  int epoch() const override { return epoch_; }
  int epochs() const override { return config_.train.epochs; }
  void set_epochs(int epochs) override { config_.train.epochs = epochs; }
  bool improved() const override { return improved_; }

  void save_model(const fs::path& file, const json& record) const override {
    const EgoEpoch& e = history_.back();
    const double selected = data_.val.size() ? e.val_loss : e.train_loss;
    save_ego_model(file, *model_,
                   {{"epoch", epoch_}, {"run", record},
                    {"stats", {{"train_loss", e.train_loss}, {"val_loss", selected}, {"val_yaw_last_deg", e.val_yaw_deg},
                               {"val_pos_last_m", e.val_pos_m}}}});
  }

  void save_state(const fs::path& file, const json& record) const override {
    json history = json::array();
    for (const auto& e : history_) history.push_back(e.to_json());
    json header = {{"kind", "state"},         {"model", config_.model.to_json()}, {"epoch", epoch_},
                   {"best_epoch", best_epoch_}, {"best_value", num(best_value_)},  {"train", config_.train.to_json()},
                   {"history", history},        {"shuffle_rng", rng_text(rng_)},   {"run", record}};
    torch::serialize::OutputArchive training = training_state(*adam_);
    write_module_checkpoint(file, std::move(header), *model_, &training);
  }

  json restore_state(const fs::path& file) override {
    CheckpointFile ck = read_checkpoint(file);
    const std::string where = file.string();
    if (ck.header.value("kind", "") != "state")
      throw InputError(where, "holds a model only, not a training state: a run of an earlier fvl, which cannot be "
                              "resumed (its best.pt loads as before); start it over (`overwrite`)");
    check_resumed_setting(where, "model", ck.header.value("model", json()).dump(), config_.model.to_json().dump());
    load_module_tensors(*model_, ck, config_.model.describe());
    restore_training_state(ck, *adam_, where);
    auto progress = read_training_progress<EgoEpoch>(ck.header, where, EgoEpoch::from_json);
    rng_ = progress.rng;
    epoch_ = progress.epoch;
    best_epoch_ = progress.best_epoch;
    history_ = std::move(progress.history);
    try {
      best_value_ = num(ck.header, "best_value", std::numeric_limits<double>::infinity());
    } catch (const json::exception& e) {
      throw InputError(where, std::string("corrupt training state: ") + e.what());
    }
    improved_ = false;
    return ck.header.value("run", json());
  }

  void write_curves(const fs::path& dir) const override { write_file_atomic(dir / "loss.csv", loss_csv(history_)); }

  const std::vector<EgoEpoch>& history() const { return history_; }
  int best_epoch() const { return best_epoch_; }
  const torch::Tensor& loss_scale() const { return scale_; }

 private:
  EgoRunConfig config_;
  const EgoTrainingData& data_;
  torch::Tensor scale_;
  std::shared_ptr<EgoModel> model_;
  std::unique_ptr<torch::optim::Adam> adam_;
  std::mt19937_64 rng_;
  int epoch_ = 0, best_epoch_ = 0;
  double best_value_ = std::numeric_limits<double>::infinity();
  bool improved_ = false;
  std::vector<EgoEpoch> history_;
};

}  // namespace

EgoRunResult train_ego_run(const fs::path& dir, const EgoRunConfig& config, const EgoTrainingData& data,
                           const RunControl& control) {
  if (data.train.size() == 0) throw InputError(config.data, "no training samples for the ego-motion predictor");
  if (control.collective) throw std::invalid_argument("train_ego_run: the ego-motion predictor trains in one process");
  EgoTrainer trainer(config, data);
  json record = config.to_json();
  record["data_summary"] = {{"train_videos", data.train_videos},
                            {"val_videos", data.val_videos},
                            {"train_samples", data.train.size()},
                            {"val_samples", data.val.size()}};
  const torch::Tensor& scale = trainer.loss_scale();
  record["loss_scale"] = {{"yaw_rad", scale[0].item<double>()},
                          {"position_m", scale[1].item<double>() * model_inputs::kEgoMetres}};
  static const char* const files[] = {"last.pt", "best.pt", "config.json", "loss.csv"};
  const FolderRun run = train_in_folder(dir, record, files, control, trainer);
  EgoRunResult result;
  result.history = trainer.history();
  result.best_epoch = trainer.best_epoch();
  result.resumed_from = run.resumed_from;
  result.best = load_ego_model(dir / "best.pt");
  return result;
}

}  // namespace fvl

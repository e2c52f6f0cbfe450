#include "fvl/train/ego_train.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <limits>
#include <random>
#include <stdexcept>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/random.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/version.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/train/run.hpp"
#include "fvl/train/trainer.hpp"

namespace fvl {
namespace fs = std::filesystem;
using nlohmann::json;

json EgoTrainOptions::to_json() const {
  return {{"epochs", epochs}, {"batch", batch},   {"lr", lr},         {"seed", seed},
          {"val_fraction", val_fraction}, {"stride", stride}, {"flip", flip}};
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

}  // namespace

EgoRunResult train_ego_run(const fs::path& dir, const EgoConfig& config, const EgoTrainOptions& options,
                           const EgoTrainingData& data, const std::string& data_path, bool overwrite) {
  if (data.train.size() == 0) throw InputError(data_path, "no training samples for the ego-motion predictor");
  const torch::Tensor scale = ego_loss_scale(data.train);
  const fs::path best = dir / "best.pt", last = dir / "last.pt";
  fs::create_directories(dir);
  if (fs::exists(best) || fs::exists(last)) {
    if (!overwrite) throw InputError(dir.string(), "already holds a training run: start it over (`overwrite`)");
    for (const char* f : {"best.pt", "last.pt", "config.json", "loss.csv"}) fs::remove(dir / f);
  }
  const json record = {{"format", "fvl-train-ego-run"},
                       {"version", 1},
                       {"data", data_path},
                       {"model", config.to_json()},
                       {"train", options.to_json()},
                       {"data_summary",
                        {{"train_videos", data.train_videos},
                         {"val_videos", data.val_videos},
                         {"train_samples", data.train.size()},
                         {"val_samples", data.val.size()}}},
                       {"loss_scale",
                        {{"yaw_rad", scale[0].item<double>()}, {"position_m", scale[1].item<double>() * model_inputs::kEgoMetres}}}};
  write_result_json(dir / "config.json", record);

  torch::manual_seed(options.seed);
  auto model = std::make_shared<EgoModel>(config);
  torch::optim::Adam adam(model->parameters(), torch::optim::AdamOptions(options.lr));
  std::mt19937_64 rng(options.seed);
  EgoRunResult result;
  double best_val = std::numeric_limits<double>::infinity();
  const std::int64_t n = data.train.size();
  Progress bar("train " + std::string(EgoConfig::kDisplayName), options.epochs, "epochs");
  for (int epoch = 1; epoch <= options.epochs; ++epoch) {
    const auto t0 = std::chrono::steady_clock::now();
    model->train();
    // A seeded permutation (torch's generator is seeded too, but this keeps the order independent of it).
    std::vector<std::int64_t> order(static_cast<std::size_t>(n));
    for (std::int64_t i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
    portable_shuffle(order.begin(), order.end(), rng);
    const auto perm = torch::tensor(order, torch::kLong);
    double sum = 0;
    std::int64_t batches = 0;
    for (const auto& [begin, end] : mini_batches(n, options.batch)) {
      const auto idx = perm.slice(0, begin, end);
      const auto loss = ego_loss(model->forward_normalised(data.train.past.index_select(0, idx)),
                                 data.train.future.index_select(0, idx), scale);
      adam.zero_grad();
      loss.backward();
      adam.step();
      sum += loss.item<double>();
      ++batches;
    }
    EgoEpoch e;
    e.epoch = epoch;
    e.train_loss = sum / static_cast<double>(std::max<std::int64_t>(1, batches));
    const Figures v = evaluate_on(*model, data.val.size() ? data.val : data.train, scale);
    e.val_loss = data.val.size() ? v.loss : std::numeric_limits<double>::quiet_NaN();
    e.val_yaw_deg = v.yaw_deg;
    e.val_pos_m = v.pos_m;
    e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    result.history.push_back(e);
    const double selected = data.val.size() ? v.loss : e.train_loss;
    json extra = {{"epoch", epoch}, {"run", record},
                  {"stats", {{"train_loss", e.train_loss}, {"val_loss", selected}, {"val_yaw_last_deg", e.val_yaw_deg},
                             {"val_pos_last_m", e.val_pos_m}}}};
    if (selected < best_val) {
      best_val = selected;
      result.best_epoch = epoch;
      save_ego_model(best, *model, extra);
    }
    save_ego_model(last, *model, extra);
    write_file_atomic(dir / "loss.csv", loss_csv(result.history));
    bar.advance(1, fmt::format("val loss {:.4f}, {:.2f} deg / {:.2f} m at +{}", selected, e.val_yaw_deg, e.val_pos_m,
                               config.future));
  }
  bar.finish();
  result.best = load_ego_model(best);
  return result;
}

}  // namespace fvl

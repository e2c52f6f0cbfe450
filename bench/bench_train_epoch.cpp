// Training throughput of a whole epoch (fvl::Trainer: shuffle, mini-batch gathering, Adam, the
// progress bar) beside the bare training step `fvl bench train` times on one fixed batch, on the
// same model, in one run. The two should match: a large gap means the trainer's overhead.
//
//   bench_train_epoch [--variant xoe] [--hidden 512] [--batch 64] [--windows 2048] [--store DIR]
//
// --store DIR also writes the generated tracks (with flow O and ego poses) as a track store, so
// `fvl train --data DIR --model xoe --val-fraction 0 --epochs 1 --out RUN` can be timed on them.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>

#include "fvl/data/store.hpp"
#include "fvl/data/window.hpp"
#include "fvl/models/model.hpp"
#include "fvl/train/trainer.hpp"

namespace {
using namespace fvl;
using Clock = std::chrono::steady_clock;

// Tracks of 60 frames (41 windows of 10 + 10 each) with noisy flow and a car driving forward.
TrackSet generated(std::int64_t windows) {
  constexpr int kFrames = 60, kPerTrack = kFrames - 19, kPerVideo = 10;
  const int tracks = static_cast<int>((windows + kPerTrack - 1) / kPerTrack);
  TrackSet set;
  std::mt19937 rng(5);
  std::normal_distribution<float> n(0, 1);
  for (int k = 0; k < tracks; ++k) {
    if (k % kPerVideo == 0) {
      VideoInfo v;
      v.name = "gen" + std::to_string(k / kPerVideo);
      v.width = 1242;
      v.height = 375;
      v.source = "bench";
      v.split = Split::Train;
      set.videos.push_back(v);
    }
    Track t;
    t.video = set.videos.back().name;
    t.id = k;
    t.label = "Car";
    t.width = 1242;
    t.height = 375;
    const float cx = 600 + 200 * n(rng), vx = 3 * n(rng);
    for (int f = 0; f < kFrames; ++f) {
      t.frames.push_back(f);
      t.boxes.push_back(Box{cx + vx * f + n(rng), 190 + n(rng), 80 + 0.5 * f, 50 + 0.3 * f});
      FlowFeature o;
      for (float& c : o) c = 2 * n(rng);
      t.flow.push_back(o);
      t.ego.push_back(Pose2{0.01 * f, 1.0 * f, 0.05 * f});
    }
    set.tracks.push_back(std::move(t));
  }
  return set;
}

}  // namespace

int main(int argc, char** argv) {
  std::string variant = "xoe", store;
  int hidden = 512, batch = 64;
  std::int64_t windows = 2048;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--variant") variant = v;
    else if (a == "--hidden") hidden = std::atoi(v.c_str());
    else if (a == "--batch") batch = std::atoi(v.c_str());
    else if (a == "--windows") windows = std::atoll(v.c_str());
    else if (a == "--store") store = v;
    else {
      std::fprintf(stderr, "unknown option %s\n", a.c_str());
      return 2;
    }
  }
  const TrackSet set = generated(windows);
  if (!store.empty()) {
    write_track_store(store, set);
    std::printf("wrote the track store %s\n", store.c_str());
  }
  const WindowSpec spec{10, 10, 1};
  const auto w = make_windows(set.tracks, spec);
  const WindowBatch data = make_batch(set.tracks, std::span(w).first(static_cast<std::size_t>(windows)), spec);
  const ModelConfig config = ModelConfig::from_cli_name(variant, hidden, 10, 10);

  // The bare step of `fvl bench train`: one fixed batch, best of 3 rounds of 5 steps.
  torch::manual_seed(0);
  auto model = make_model(config);
  model->train();
  const WindowBatch b = data.select(torch::arange(batch, torch::kLong));
  const torch::Tensor target = target_offsets(b);
  torch::optim::Adam opt(model->parameters(), torch::optim::AdamOptions(5e-4));
  double best = 1e30;
  for (int r = 0; r < 3; ++r) {
    const auto start = Clock::now();
    for (int i = 0; i < 5; ++i) {
      opt.zero_grad();
      torch::sqrt(torch::mse_loss(model->forward(b), target)).backward();
      opt.step();
    }
    best = std::min(best, std::chrono::duration<double>(Clock::now() - start).count() / 5);
  }
  const double step_rate = batch / best;

  // A whole epoch of the trainer over the same windows (no validation).
  torch::manual_seed(0);
  TrainOptions o;
  o.batch = batch;
  o.epochs = 1;
  Trainer trainer(make_model(config), o, data, WindowBatch{});
  const EpochStats s = trainer.run_epoch();
  const double epoch_rate = static_cast<double>(data.size()) / s.seconds;

  std::printf("\n%s hidden %d batch %d, %lld windows\n", config.display_name().c_str(), hidden, batch,
              static_cast<long long>(data.size()));
  std::printf("%-34s %10.1f samples/s\n", "bare step (fvl bench train)", step_rate);
  std::printf("%-34s %10.1f samples/s\n", "Trainer epoch (fvl train)", epoch_rate);
  std::printf("%-34s %10.2f\n", "epoch / step", epoch_rate / step_rate);
  return 0;
}

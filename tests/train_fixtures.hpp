#pragma once
// Fixtures of the training tests: a tiny FutureModel (the trainer is generic over FutureModel, so
// the loop, resume and checkpoint errors are tested without the paper's models) and generated
// tracks whose future is a smooth function of their past.

#include <cmath>
#include <random>
#include <string>

#include <torch/torch.h>

#include "fvl/data/track.hpp"
#include "fvl/data/window.hpp"
#include "fvl/models/model.hpp"

namespace fvl::test {

/// A two-layer perceptron from the normalised past offsets (X_t - X_t0) / (W, H, W, H) to the
/// normalised future offsets. `hidden` is its width; config().variant is only carried along.
class TinyModel : public FutureModel {
 public:
  explicit TinyModel(ModelConfig config, bool extra_layer = false) : config_(std::move(config)) {
    in_ = register_module("input", torch::nn::Linear(config_.past * 4, config_.hidden));
    if (extra_layer) mid_ = register_module("mid", torch::nn::Linear(config_.hidden, config_.hidden));
    out_ = register_module("output", torch::nn::Linear(config_.hidden, config_.future * 4));
    scale_ = register_buffer("scale", torch::full({1}, 10.0));
  }
  torch::Tensor forward(const WindowBatch& b) override {
    const auto n = b.past_boxes.size(0);
    const torch::Tensor wh = b.image_size.to(torch::kFloat).repeat({1, 2}).view({n, 1, 4});
    const torch::Tensor last = b.past_boxes.select(1, config_.past - 1).unsqueeze(1);
    torch::Tensor x = ((b.past_boxes - last) / wh).reshape({n, -1}) * scale_;
    x = torch::tanh(in_->forward(x));
    if (mid_) x = torch::tanh(mid_->forward(x));
    return out_->forward(x).view({n, config_.future, 4}) / scale_;
  }
  const ModelConfig& config() const override { return config_; }

 private:
  ModelConfig config_;
  torch::nn::Linear in_{nullptr}, mid_{nullptr}, out_{nullptr};
  torch::Tensor scale_;
};

inline ModelConfig tiny_config(Variant v = Variant::X, int hidden = 8, int past = 4, int future = 3) {
  ModelConfig c;
  c.kind = "rnn_ed";
  c.variant = v;
  c.hidden = hidden;
  c.past = past;
  c.future = future;
  return c;
}

inline std::shared_ptr<FutureModel> make_tiny(const ModelConfig& c) { return std::make_shared<TinyModel>(c); }

/// `videos` videos of `tracks_per_video` tracks each, 640x480, `frames` frames per track: boxes
/// moving with constant velocity and growth (so the future follows from the past), plus small
/// noise. Every video is on `split`.
inline TrackSet generated_tracks(int videos, int tracks_per_video, int frames, unsigned seed = 7,
                                 Split split = Split::Train, const std::string& prefix = "v") {
  TrackSet set;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 0.3);
  for (int v = 0; v < videos; ++v) {
    VideoInfo info;
    info.name = prefix + std::to_string(v);
    info.width = 640;
    info.height = 480;
    info.source = "test";
    info.split = split;
    set.videos.push_back(info);
    for (int k = 0; k < tracks_per_video; ++k) {
      Track t;
      t.video = info.name;
      t.id = k + 1;
      t.label = "Car";
      t.width = 640;
      t.height = 480;
      const double cx = 320 + 150 * u(rng), cy = 240 + 60 * u(rng), w = 60 + 20 * u(rng), h = 40 + 10 * u(rng);
      const double vx = 6 * u(rng), vy = 2 * u(rng), g = 1 + 0.02 * u(rng);
      for (int f = 0; f < frames; ++f) {
        t.frames.push_back(f);
        const double s = std::pow(g, f);
        t.boxes.push_back(Box{cx + vx * f + noise(rng), cy + vy * f + noise(rng), w * s, h * s});
      }
      set.tracks.push_back(std::move(t));
    }
  }
  return set;
}

/// `b` random windows of `tau` past and `delta` future frames on a 1242 x 375 image: boxes, and
/// the flow O and the ego-motion (past and planned) when asked.
inline WindowBatch random_batch(int64_t b, int tau, int delta, bool flow = true, bool ego = true) {
  WindowBatch w;
  w.image_size = torch::tensor({1242.f, 375.f}).repeat({b, 1});
  w.past_boxes = torch::rand({b, tau, 4}) * torch::tensor({1242.f, 375.f, 200.f, 100.f}) + 5;
  w.future_boxes = torch::rand({b, delta, 4}) * 100;
  if (flow) w.past_flow = torch::randn({b, tau, 50}) * 10;
  if (ego) {
    w.planned_ego = torch::randn({b, delta, 3});
    w.past_ego = torch::randn({b, tau, 3});
  }
  return w;
}

/// Largest absolute difference between the parameters of two models of the same layout.
inline double max_param_difference(FutureModel& a, FutureModel& b) {
  const auto pa = a.parameters(), pb = b.parameters();
  double d = 0;
  for (std::size_t i = 0; i < pa.size(); ++i) d = std::max(d, (pa[i] - pb[i]).abs().max().item<double>());
  return d;
}

}  // namespace fvl::test

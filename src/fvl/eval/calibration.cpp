#include "fvl/eval/calibration.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/eval/multimodal.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

nlohmann::json SpreadCalibration::to_json() const {
  return {{"spread", spread}, {"level", level},     {"coverage_drawn", coverage_drawn},
          {"coverage", coverage}, {"windows", windows}, {"samples", samples}};
}

namespace {

// The share of windows whose true point lies in the `level` region of the futures
// best + s (samples - best): samples [K, B, 1, 4], best and truth [B, 1, 4].
double coverage_at(const torch::Tensor& best, const torch::Tensor& samples, const torch::Tensor& truth, double s,
                   const SampleMetricOptions& o) {
  const SampleWindowMetrics m = compute_sample_metrics(best.unsqueeze(0) + s * (samples - best.unsqueeze(0)), truth, o);
  return summarize(m).coverage_at(o.levels.front(), -1);
}

// Puts back the model's spread and training mode however the calibration ends.
struct RestoreModel {
  FutureModel& model;
  double spread;
  bool training;
  ~RestoreModel() {
    model.set_spread(spread);
    model.train(training);
  }
};

}  // namespace

SpreadCalibration calibrate_spread(FutureModel& model, const WindowBatch& windows,
                                   const SpreadCalibrationOptions& options) {
  const std::string name = model.config().display_name();
  if (!model.stochastic()) throw std::invalid_argument(name + " draws no futures: it has no spread to calibrate");
  if (!(options.level > 0 && options.level < 1) || options.samples < 2 || !(options.min_spread > 0) ||
      !(options.max_spread > options.min_spread) || options.iterations < 1 || options.max_windows < 0)
    throw std::invalid_argument("calibrate_spread: bad options");
  const std::int64_t n = windows.size();
  if (n == 0) throw InputError(name, "no held-out windows to choose the spread of its futures on");
  const int delta = model.config().future;
  if (windows.future_boxes.size(1) < delta)
    throw InputError(name, fmt::format("the windows have {} future frames, the model predicts {}",
                                       windows.future_boxes.size(1), delta));
  const WindowBatch w = options.max_windows > 0 && n > options.max_windows
                            ? windows.select((torch::arange(options.max_windows, torch::kInt64) * n).div(options.max_windows, "floor"))
                            : windows;
  const RestoreModel restore{model, model.config().cvae.spread, model.is_training()};
  model.set_spread(1);
  model.eval();
  torch::NoGradGuard no_grad;
  torch::Generator generator = make_generator(options.seed);
  std::vector<torch::Tensor> best, samples;
  constexpr std::int64_t kChunk = 256;
  for (std::int64_t b = 0; b < w.size(); b += kChunk) {
    const WindowBatch part = w.slice(b, std::min(w.size(), b + kChunk));
    best.push_back(offsets_to_boxes(model.forward(part), part).narrow(1, delta - 1, 1));
    samples.push_back(offsets_to_boxes(model.sample(part, options.samples, generator), part).narrow(2, delta - 1, 1));
  }
  const torch::Tensor best_all = torch::cat(best, 0), samples_all = torch::cat(samples, 1);
  const torch::Tensor truth = w.future_boxes.narrow(1, delta - 1, 1);
  SampleMetricOptions metric;
  metric.levels = {options.level};
  metric.hdr_points = options.samples;
  metric.point = options.point;
  auto coverage = [&](double s) { return coverage_at(best_all, samples_all, truth, s, metric); };

  SpreadCalibration r;
  r.level = options.level;
  r.windows = w.size();
  r.samples = options.samples;
  r.coverage_drawn = coverage(1);
  double lo = std::log(options.min_spread), hi = std::log(options.max_spread);
  if (coverage(options.max_spread) < options.level) {
    r.spread = options.max_spread;
  } else if (coverage(options.min_spread) >= options.level) {
    r.spread = options.min_spread;
  } else {  // coverage(lo) < level <= coverage(hi)
    for (int i = 0; i < options.iterations; ++i) {
      const double mid = (lo + hi) / 2;
      (coverage(std::exp(mid)) < options.level ? lo : hi) = mid;
    }
    r.spread = std::exp(hi);
  }
  r.coverage = coverage(r.spread);
  return r;
}

}  // namespace fvl

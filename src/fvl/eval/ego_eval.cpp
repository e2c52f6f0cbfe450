#include "fvl/eval/ego_eval.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/quantile.hpp"

namespace fvl {
namespace {

std::vector<double> to_vector(const torch::Tensor& t) {
  const auto c = t.to(torch::kFloat64).contiguous();
  return {c.data_ptr<double>(), c.data_ptr<double>() + c.numel()};
}

}  // namespace

EgoErrors ego_errors(const torch::Tensor& predicted, const torch::Tensor& truth, int step) {
  const auto d = (predicted.select(1, step - 1) - truth.select(1, step - 1)).to(torch::kFloat64);
  const auto yaw = torch::atan2(torch::sin(d.select(1, 0)), torch::cos(d.select(1, 0))).abs() * (180.0 / std::numbers::pi);
  const auto pos = torch::sqrt(d.select(1, 1).square() + d.select(1, 2).square());
  const auto y = to_vector(yaw), p = to_vector(pos);
  EgoErrors e;
  e.yaw_mean_deg = yaw.mean().item<double>();
  e.pos_mean_m = pos.mean().item<double>();
  e.yaw_p90_deg = quantile(y, 0.9);
  e.pos_p90_m = quantile(p, 0.9);
  return e;
}

EgoEvalTable evaluate_ego(const std::vector<EgoRuns>& rows, const EgoWindows& samples, const std::string& dataset) {
  if (samples.size() == 0)
    throw InputError(dataset, "no ego-motion samples to evaluate (no video with the camera car's poses over past + "
                              "future frames)");
  EgoEvalTable t;
  t.dataset = dataset;
  t.samples = static_cast<std::size_t>(samples.size());
  const int delta = static_cast<int>(samples.future.size(1));
  for (double s : {0.5, 1.0}) {
    const int step = std::clamp(static_cast<int>(std::lround(s * samples.fps)), 1, delta);
    if (!t.steps.empty() && t.steps.back() == step) continue;
    t.steps.push_back(step);
    t.seconds.push_back(step / samples.fps);
  }
  for (const EgoRuns& r : rows) {
    if (r.runs.empty()) throw std::invalid_argument("evaluate_ego: a row without runs");
    EgoRow row;
    row.name = r.name.empty() ? r.runs.front()->name() : r.name;
    row.runs = static_cast<int>(r.runs.size());
    std::vector<std::vector<EgoErrors>> per_run;  // [run][horizon]
    for (EgoPredictor* p : r.runs) {
      const auto predicted = p->predict(samples.past, delta);
      if (!torch::isfinite(predicted).all().item<bool>())
        throw InputError(dataset, p->name() + " predicted a NaN or infinite ego-motion");
      std::vector<EgoErrors> at;
      for (int step : t.steps) at.push_back(ego_errors(predicted, samples.future, step));
      per_run.push_back(at);
    }
    for (std::size_t h = 0; h < t.steps.size(); ++h) {
      EgoErrors mean, sd;
      const double n = static_cast<double>(per_run.size());
      auto fields = [](EgoErrors& e) {
        return std::array<double*, 4>{&e.yaw_mean_deg, &e.yaw_p90_deg, &e.pos_mean_m, &e.pos_p90_m};
      };
      auto mf = fields(mean), sf = fields(sd);
      for (std::size_t k = 0; k < 4; ++k) {
        double m = 0;
        for (auto& run : per_run) m += *fields(run[h])[k];
        m /= n;
        double v = 0;
        for (auto& run : per_run) v += (*fields(run[h])[k] - m) * (*fields(run[h])[k] - m);
        *mf[k] = m;
        *sf[k] = per_run.size() > 1 ? std::sqrt(v / (n - 1)) : 0.0;
      }
      row.at.push_back(mean);
      row.at_std.push_back(sd);
    }
    t.rows.push_back(row);
  }
  return t;
}

std::string EgoEvalTable::format_text() const {
  std::string out = fmt::format("Future ego-motion E on {}: {} samples (video time steps), error against the recorded "
                                "poses\nyaw in degrees, position in metres: mean / 90th percentile\n",
                                dataset, samples);
  bool spread = false;
  for (const auto& r : rows) spread = spread || r.runs > 1;
  if (spread) out += "rows of several runs: mean ± std over the runs\n";
  const int cw = spread ? 30 : 18;
  std::size_t nw = 10;
  for (const auto& r : rows) nw = std::max(nw, r.name.size() + (r.runs > 1 ? 5 : 0));
  out += fmt::format("\n{:<{}}", "Predictor", nw);
  for (double s : seconds) out += fmt::format(" | {:^{}} | {:^{}}", fmt::format("yaw +{:.1f} s", s), cw, fmt::format("position +{:.1f} s", s), cw);
  out += '\n';
  out.append(nw + seconds.size() * static_cast<std::size_t>(2 * cw + 6), '-');
  out += '\n';
  auto cell = [&](double m, double p, double sm, double sp, bool several) {
    if (several) return fmt::format("{:.2f}±{:.2f} / {:.2f}±{:.2f}", m, sm, p, sp);
    return fmt::format("{:.2f} / {:.2f}", m, p);
  };
  for (const auto& r : rows) {
    out += fmt::format("{:<{}}", r.runs > 1 ? fmt::format("{} (x{})", r.name, r.runs) : r.name, nw);
    for (std::size_t h = 0; h < steps.size(); ++h) {
      const auto& a = r.at[h];
      const auto& s = r.at_std[h];
      out += fmt::format(" | {:^{}} | {:^{}}", cell(a.yaw_mean_deg, a.yaw_p90_deg, s.yaw_mean_deg, s.yaw_p90_deg, r.runs > 1), cw,
                         cell(a.pos_mean_m, a.pos_p90_m, s.pos_mean_m, s.pos_p90_m, r.runs > 1), cw);
    }
    out += "\n";
  }
  return out;
}

nlohmann::json EgoEvalTable::to_json() const {
  using nlohmann::json;
  auto errors = [](const EgoErrors& e) {
    return json{{"yaw_mean_deg", e.yaw_mean_deg}, {"yaw_p90_deg", e.yaw_p90_deg}, {"pos_mean_m", e.pos_mean_m},
                {"pos_p90_m", e.pos_p90_m}};
  };
  json rs = json::array();
  for (const auto& r : rows) {
    json at = json::array();
    for (std::size_t h = 0; h < steps.size(); ++h)
      at.push_back({{"step", steps[h]}, {"seconds", seconds[h]}, {"mean", errors(r.at[h])}, {"std", errors(r.at_std[h])}});
    rs.push_back({{"model", r.name}, {"runs", r.runs}, {"horizons", at}});
  }
  return {{"dataset", dataset}, {"samples", samples}, {"rows", rs}};
}

}  // namespace fvl

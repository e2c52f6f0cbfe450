#include "fvl/eval/evaluate.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <tuple>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/models/baselines.hpp"

namespace fvl {

std::vector<bool> easy_mask(const WindowBatch& batch, int future, double* threshold, MetricPoint point) {
  ConstAccelBaseline ca;
  const auto m = compute_metrics(ca.predict(batch, future), batch.future_boxes, point);
  double mean = 0;
  for (double f : m.fde) mean += f;
  mean = m.size() ? mean / static_cast<double>(m.size()) : 0.0;
  if (threshold) *threshold = mean;
  std::vector<bool> easy(m.size());
  for (std::size_t i = 0; i < m.size(); ++i) easy[i] = m.fde[i] < mean;
  return easy;
}

namespace {
torch::Tensor predict_in_chunks(Predictor& model, const WindowBatch& batch, int future, std::int64_t chunk) {
  std::vector<torch::Tensor> parts;
  for (std::int64_t b = 0; b < batch.size(); b += chunk)
    parts.push_back(model.predict(batch.slice(b, std::min(batch.size(), b + chunk)), future));
  return parts.empty() ? torch::empty({0, future, 4}) : torch::cat(parts, 0);
}

// Mean and sample standard deviation over runs, figure by figure and step by step.
void mean_and_std(const std::vector<MetricSummary>& runs, MetricSummary& mean, MetricSummary& spread) {
  mean = runs.front();
  spread = MetricSummary{};
  spread.count = mean.count;
  const std::size_t n = runs.size(), steps = mean.step_de.size();
  spread.step_de.assign(steps, 0.0);
  spread.step_iou.assign(steps, 0.0);
  if (n == 1) return;
  auto both = [&](auto field) {
    double m = 0;
    for (const auto& r : runs) m += field(r);
    m /= static_cast<double>(n);
    double v = 0;
    for (const auto& r : runs) v += (field(r) - m) * (field(r) - m);
    return std::pair{m, std::sqrt(v / static_cast<double>(n - 1))};
  };
  std::tie(mean.fde, spread.fde) = both([](const MetricSummary& r) { return r.fde; });
  std::tie(mean.ade, spread.ade) = both([](const MetricSummary& r) { return r.ade; });
  std::tie(mean.fiou, spread.fiou) = both([](const MetricSummary& r) { return r.fiou; });
  for (std::size_t i = 0; i < steps; ++i) {
    std::tie(mean.step_de[i], spread.step_de[i]) = both([i](const MetricSummary& r) { return r.step_de[i]; });
    std::tie(mean.step_iou[i], spread.step_iou[i]) = both([i](const MetricSummary& r) { return r.step_iou[i]; });
  }
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}
}  // namespace

EvaluationTable evaluate(const std::vector<Predictor*>& models, const WindowBatch& batch, const WindowSpec& spec,
                         const std::string& dataset, MetricPoint point, std::int64_t chunk) {
  std::vector<ModelRuns> rows;
  for (Predictor* m : models) rows.push_back({"", {m}});
  return evaluate(rows, batch, spec, dataset, point, chunk);
}

EvaluationTable evaluate(const std::vector<ModelRuns>& models, const WindowBatch& batch, const WindowSpec& spec,
                         const std::string& dataset, MetricPoint point, std::int64_t chunk) {
  if (batch.size() == 0) throw InputError(dataset, "no test windows to evaluate (tracks shorter than past + future frames?)");
  EvaluationTable table;
  table.dataset = dataset;
  table.spec = spec;
  table.point = point;
  table.windows = static_cast<std::size_t>(batch.size());
  table.easy = easy_mask(batch, spec.future, &table.easy_threshold, point);
  const std::vector<bool>& easy = table.easy;
  std::vector<bool> hard(easy.size());
  for (std::size_t i = 0; i < easy.size(); ++i) hard[i] = !easy[i];
  for (bool e : easy) (e ? table.easy_count : table.challenging_count)++;
  std::int64_t total = 0;
  for (const auto& m : models) total += static_cast<std::int64_t>(m.runs.size());
  Progress bar("evaluate", total, "runs");
  for (const ModelRuns& group : models) {
    if (group.runs.empty()) throw std::invalid_argument("evaluate: a row without runs");
    ModelResult row;
    row.model = group.name.empty() ? group.runs.front()->name() : group.name;
    std::vector<MetricSummary> e, c, a;
    for (Predictor* model : group.runs) {
      if (model->uses_flow() && !batch.has_flow())
        throw InputError(dataset, model->name() + " needs flow features (O), but the data has none");
      if (model->uses_ego() && !batch.has_ego())
        throw InputError(dataset, model->name() + " needs ego-motion (E), but the data has none");
      torch::NoGradGuard no_grad;
      const auto predicted = predict_in_chunks(*model, batch, spec.future, chunk);
      if (!torch::isfinite(predicted).all().item<bool>())
        throw InputError(dataset, model->name() + " predicted a NaN or infinite box");
      const auto m = compute_metrics(predicted, batch.future_boxes, point);
      e.push_back(summarize(m, easy));
      c.push_back(summarize(m, hard));
      a.push_back(summarize(m));
      row.run_fde.push_back(m.fde);
      if (group.runs.size() > 1) row.runs.push_back({model->name(), e.back(), c.back(), a.back(), {}, {}, {}, {}, {}});
      bar.advance(1, model->name());
    }
    mean_and_std(e, row.easy, row.easy_std);
    mean_and_std(c, row.challenging, row.challenging_std);
    mean_and_std(a, row.all, row.all_std);
    table.rows.push_back(std::move(row));
  }
  bar.finish();
  return table;
}

const ModelResult* EvaluationTable::row(const std::string& model) const {
  for (const auto& r : rows)
    if (r.model == model) return &r;
  return nullptr;
}

FdeComparison compare_fde(const ModelResult& model, const ModelResult& reference, const std::vector<int>& group,
                          const std::vector<bool>& mask, int replicates, std::uint64_t seed) {
  if (model.run_fde.empty() || reference.run_fde.empty()) throw std::invalid_argument("compare_fde: rows without runs");
  const std::size_t n = model.run_fde.front().size();
  if (reference.run_fde.front().size() != n || group.size() != n || (!mask.empty() && mask.size() != n))
    throw std::invalid_argument("compare_fde: per-window vectors of different lengths");
  FdeComparison out;
  out.model = model.model;
  out.reference = reference.model;
  out.replicates = replicates;
  // Per group and run pair: the sum of the differences and the window count.
  std::map<int, std::size_t> group_index;
  std::vector<std::size_t> window_group(n);
  for (std::size_t w = 0; w < n; ++w) {
    if (!mask.empty() && !mask[w]) continue;
    window_group[w] = group_index.emplace(group[w], group_index.size()).first->second;
  }
  const std::size_t G = group_index.size(), Rm = model.run_fde.size(), Rr = reference.run_fde.size();
  out.groups = G;
  if (G == 0) return out;
  // sums[g][i * Rr + j]: sum over group g's windows of model run i's FDE minus reference run j's.
  std::vector<std::vector<double>> sums(G, std::vector<double>(Rm * Rr, 0.0));
  std::vector<double> counts(G, 0.0);
  double mean_difference = 0;
  for (std::size_t w = 0; w < n; ++w) {
    if (!mask.empty() && !mask[w]) continue;
    const std::size_t g = window_group[w];
    counts[g] += 1;
    ++out.windows;
    double avg_m = 0, avg_r = 0;
    for (std::size_t i = 0; i < Rm; ++i) avg_m += model.run_fde[i][w];
    for (std::size_t j = 0; j < Rr; ++j) avg_r += reference.run_fde[j][w];
    mean_difference += avg_m / static_cast<double>(Rm) - avg_r / static_cast<double>(Rr);
    for (std::size_t i = 0; i < Rm; ++i)
      for (std::size_t j = 0; j < Rr; ++j) sums[g][i * Rr + j] += model.run_fde[i][w] - reference.run_fde[j][w];
  }
  out.difference = mean_difference / static_cast<double>(out.windows);
  std::mt19937_64 rng(seed);
  // Indices by multiplication of 64-bit draws: the same on every standard library.
  auto below = [&rng](std::size_t k) { return static_cast<std::size_t>((static_cast<unsigned __int128>(rng()) * k) >> 64); };
  std::vector<double> stats(static_cast<std::size_t>(replicates));
  for (int b = 0; b < replicates; ++b) {
    const std::size_t pair = below(Rm) * Rr + below(Rr);
    double sum = 0, count = 0;
    for (std::size_t k = 0; k < G; ++k) {
      const std::size_t g = below(G);
      sum += sums[g][pair];
      count += counts[g];
    }
    stats[static_cast<std::size_t>(b)] = sum / count;
  }
  out.lower = percentile(stats, 0.025);
  out.upper = percentile(stats, 0.975);
  return out;
}

nlohmann::json FdeComparison::to_json() const {
  return {{"model", model},         {"reference", reference}, {"case", which},        {"windows", windows},
          {"groups", groups},       {"fde_difference", difference}, {"ci95", {lower, upper}},
          {"replicates", replicates}};
}

std::string EvaluationTable::format_text() const {
  bool spread = false;
  for (const auto& r : rows) spread = spread || r.run_fde.size() > 1;
  // With several runs every cell is "mean +- std" (one run: "+- 0" would claim a spread we do not know).
  auto cell_of = [&](const ModelResult& r, const MetricSummary& s, const MetricSummary& sd) {
    if (s.count == 0) return std::string("-");
    if (!spread) return fmt::format("{:.2f} / {:.2f} / {:.2f}", s.fde, s.ade, s.fiou);
    if (r.run_fde.size() < 2) return fmt::format("{:.2f} / {:.2f} / {:.2f}", s.fde, s.ade, s.fiou);
    return fmt::format("{:.2f}±{:.2f} / {:.2f}±{:.2f} / {:.2f}±{:.2f}", s.fde, sd.fde, s.ade, sd.ade, s.fiou, sd.fiou);
  };
  const int cw = spread ? 40 : 24;
  std::size_t name_w = 10;
  for (const auto& r : rows) name_w = std::max(name_w, r.model.size() + (r.run_fde.size() > 1 ? 6 : 0));
  std::string out;
  out += fmt::format("{}: {} test windows of {} past + {} future frames (stride {})\n", dataset, windows, spec.past, spec.future, spec.stride);
  out += fmt::format("easy: ConstAccel FDE < {:.2f} px (its mean): {} windows; challenging: {} windows\n", easy_threshold, easy_count, challenging_count);
  out += fmt::format("metrics FDE / ADE in pixels at the boxes' {}, FIOU in [0, 1]\n\n",
                     point == MetricPoint::TopLeft ? "top-left corners" : "centres");
  if (spread) out += "rows of several training runs: mean ± sample standard deviation over the runs\n";
  out += "\n";
  const std::string header =
      fmt::format("{:<{}} | {:^{}} | {:^{}} | {:^{}}\n", "Model", name_w, "Easy Cases", cw, "Challenging Cases", cw, "All Cases", cw);
  out += header;
  out += fmt::format("{:<{}} | {:^{}} | {:^{}} | {:^{}}\n", "", name_w, "FDE / ADE / FIOU", cw, "FDE / ADE / FIOU", cw,
                     "FDE / ADE / FIOU", cw);
  out += std::string(name_w + 9 + 3 * static_cast<std::size_t>(cw), '-') + "\n";
  for (const auto& r : rows) {
    const std::string name = r.run_fde.size() > 1 ? fmt::format("{} (x{})", r.model, r.run_fde.size()) : r.model;
    out += fmt::format("{:<{}} | {:^{}} | {:^{}} | {:^{}}\n", name, name_w, cell_of(r, r.easy, r.easy_std), cw,
                       cell_of(r, r.challenging, r.challenging_std), cw, cell_of(r, r.all, r.all_std), cw);
  }
  if (!comparisons.empty()) {
    out += "\nFDE difference against the reference, px (negative: lower FDE than the reference); 95% interval of a\n"
           "paired bootstrap over the test tracks and the training runs\n";
    for (const auto& c : comparisons)
      out += fmt::format("  {:<14} - {:<14} {:<12} {:+7.2f}  [{:+7.2f}, {:+7.2f}]  {}\n", c.model, c.reference, c.which,
                         c.difference, c.lower, c.upper,
                         c.model_better() ? "lower" : (c.reference_better() ? "higher" : "not distinguishable"));
  }
  return out;
}

nlohmann::json EvaluationTable::to_json() const {
  using nlohmann::json;
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  auto summary = [&](const MetricSummary& s) {
    return json{{"fde", num(s.fde)}, {"ade", num(s.ade)}, {"fiou", num(s.fiou)}, {"count", s.count},
                {"step_de", s.step_de}, {"step_iou", s.step_iou}};
  };
  auto spread = [&](const MetricSummary& s) {
    return json{{"fde", num(s.fde)}, {"ade", num(s.ade)}, {"fiou", num(s.fiou)}, {"step_de", s.step_de}};
  };
  json rows_json = json::array();
  for (const auto& r : rows) {
    json row{{"model", r.model}, {"easy", summary(r.easy)}, {"challenging", summary(r.challenging)},
             {"all", summary(r.all)}, {"runs", r.run_fde.size()}};
    if (r.run_fde.size() > 1) {
      row["std"] = {{"easy", spread(r.easy_std)}, {"challenging", spread(r.challenging_std)}, {"all", spread(r.all_std)}};
      json runs = json::array();
      for (const auto& run : r.runs)
        runs.push_back({{"model", run.model}, {"easy", summary(run.easy)}, {"challenging", summary(run.challenging)},
                        {"all", summary(run.all)}});
      row["per_run"] = runs;
    }
    rows_json.push_back(row);
  }
  json comparisons_json = json::array();
  for (const auto& c : comparisons) comparisons_json.push_back(c.to_json());
  return {{"dataset", dataset}, {"past", spec.past}, {"future", spec.future}, {"stride", spec.stride},
          {"point", to_string(point)}, {"windows", windows}, {"easy_threshold_px", easy_threshold}, {"easy_windows", easy_count},
          {"challenging_windows", challenging_count}, {"rows", rows_json}, {"comparisons", comparisons_json}};
}

}  // namespace fvl

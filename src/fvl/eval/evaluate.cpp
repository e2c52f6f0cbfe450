#include "fvl/eval/evaluate.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <random>
#include <tuple>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/quantile.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/kernels/gemm.hpp"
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
}  // namespace

PrecisionDifference precision_difference(Predictor& model, const WindowBatch& batch, int future,
                                         kernels::Precision after, std::int64_t chunk) {
  PrecisionDifference d;
  d.model = model.name();
  d.windows = static_cast<std::size_t>(batch.size());
  d.bf16_ran = kernels::effective(kernels::Precision::Bf16) == kernels::Precision::Bf16;
  model.set_precision(kernels::Precision::Fp32);
  const torch::Tensor fp32 = predict_in_chunks(model, batch, future, chunk);
  model.set_precision(kernels::Precision::Bf16);
  const torch::Tensor bf16 = predict_in_chunks(model, batch, future, chunk);
  model.set_precision(after);
  if (d.windows == 0) return d;
  const torch::Tensor diff = (bf16 - fp32).to(torch::kDouble).abs();
  d.max_px = diff.max().item<double>();
  d.mean_px = diff.mean().item<double>();
  d.max_centre_px = diff.narrow(2, 0, 2).square().sum(2).sqrt().max().item<double>();
  const MetricSummary a = summarize(compute_metrics(fp32, batch.future_boxes)),
                      b = summarize(compute_metrics(bf16, batch.future_boxes));
  d.fde_fp32 = a.fde, d.ade_fp32 = a.ade, d.fde_bf16 = b.fde, d.ade_bf16 = b.ade;
  return d;
}

nlohmann::json PrecisionDifference::to_json() const {
  return {{"model", model},         {"windows", windows},   {"bf16_ran", bf16_ran},
          {"max_px", max_px},       {"mean_px", mean_px},   {"max_centre_px", max_centre_px},
          {"fde_fp32", fde_fp32},   {"fde_bf16", fde_bf16}, {"ade_fp32", ade_fp32},
          {"ade_bf16", ade_bf16}};
}

namespace {

// Every figure of a summary, for the mean and spread over runs: the scalars, then the curves.
std::vector<double*> figures(MetricSummary& s) {
  std::vector<double*> f{&s.fde, &s.ade, &s.fiou};
  for (auto& v : s.step_de) f.push_back(&v);
  for (auto& v : s.step_iou) f.push_back(&v);
  return f;
}
std::vector<double*> figures(SampleSummary& s) {
  std::vector<double*> f{&s.min_ade, &s.min_fde, &s.mean_ade, &s.mean_fde, &s.kde_nll};
  for (auto& v : s.step_nll) f.push_back(&v);
  for (auto& level : s.coverage)
    for (auto& v : level) f.push_back(&v);
  return f;
}

// Mean and sample standard deviation over runs, figure by figure and step by step (one run: the
// run itself, spread zero).
template <class Summary>
void mean_and_std(const std::vector<Summary>& runs, Summary& mean, Summary& spread) {
  mean = runs.front();
  spread = runs.front();
  const auto m = figures(mean), sd = figures(spread);
  std::vector<std::vector<double>> values;  // [run][figure]
  for (Summary r : runs) {
    values.emplace_back();
    for (const double* f : figures(r)) values.back().push_back(*f);
  }
  const double n = static_cast<double>(runs.size());
  for (std::size_t f = 0; f < m.size(); ++f) {
    double sum = 0, v = 0;
    for (const auto& run : values) sum += run[f];
    const double mu = sum / n;
    for (const auto& run : values) v += (run[f] - mu) * (run[f] - mu);
    *m[f] = mu;
    *sd[f] = runs.size() > 1 ? std::sqrt(v / (n - 1)) : 0.0;
  }
}

}  // namespace

EvaluationTable evaluate(const std::vector<Predictor*>& models, const WindowBatch& batch, const WindowSpec& spec,
                         const std::string& dataset, MetricPoint point, std::int64_t chunk) {
  std::vector<ModelRuns> rows;
  for (Predictor* m : models) rows.push_back({"", {m}});
  return evaluate(rows, batch, spec, dataset, point, chunk);
}

std::vector<std::int64_t> kde_window_sample(std::int64_t windows, const SampleOptions& sampling) {
  std::vector<std::int64_t> all(static_cast<std::size_t>(std::max<std::int64_t>(windows, 0)));
  std::iota(all.begin(), all.end(), std::int64_t{0});
  if (sampling.kde_windows <= 0 || sampling.kde_windows >= windows) return all;
  // A partial Fisher-Yates shuffle with its own engine: the same windows on every platform.
  std::mt19937_64 engine(sampling.seed);
  for (std::int64_t i = 0; i < sampling.kde_windows; ++i) {
    const auto j = i + static_cast<std::int64_t>(engine() % static_cast<std::uint64_t>(windows - i));
    std::swap(all[static_cast<std::size_t>(i)], all[static_cast<std::size_t>(j)]);
  }
  all.resize(static_cast<std::size_t>(sampling.kde_windows));
  std::sort(all.begin(), all.end());
  return all;
}

std::int64_t sampled_futures(bool stochastic, std::int64_t windows, const SampleOptions& sampling) {
  if (!stochastic || sampling.best_of < 1) return windows;
  const std::int64_t kde = std::max(sampling.best_of, sampling.kde_samples);
  const auto sampled = static_cast<std::int64_t>(kde_window_sample(windows, sampling).size());
  return sampled == windows || kde < 2 ? windows * kde : windows * sampling.best_of + sampled * kde;
}

namespace {
// Figures of `k` futures per window of `batch`, drawn in chunks of at most sampling.max_batch.
SampleWindowMetrics sampled_pass(Predictor& model, const WindowBatch& batch, int future, int k,
                                 const SampleMetricOptions& o, const SampleOptions& sampling, torch::Generator& generator,
                                 const std::function<void(std::int64_t)>& progress) {
  const bool stochastic = model.stochastic();
  const std::int64_t windows = std::max<std::int64_t>(1, sampling.max_batch / k);
  SampleWindowMetrics all;
  for (std::int64_t b = 0; b < batch.size(); b += windows) {
    throw_if_stop_requested(fmt::format("evaluation stopped in {}'s sampled futures; nothing written", model.name()));
    const WindowBatch part = batch.slice(b, std::min(batch.size(), b + windows));
    const torch::Tensor samples =
        stochastic ? model.predict_samples(part, future, k, generator) : model.predict(part, future).unsqueeze(0);
    if (!torch::isfinite(samples).all().item<bool>())
      throw InputError(model.name(), "sampled a NaN or infinite box");
    SampleWindowMetrics m = compute_sample_metrics(samples, part.future_boxes, o);
    if (progress) progress(part.size() * samples.size(0));
    if (b == 0) {
      all = std::move(m);
      continue;
    }
    using Figures = std::vector<double>;
    for (auto [to, from] : std::initializer_list<std::pair<Figures*, const Figures*>>{
             {&all.min_ade, &m.min_ade}, {&all.min_fde, &m.min_fde}, {&all.mean_ade, &m.mean_ade}, {&all.mean_fde, &m.mean_fde}})
      to->insert(to->end(), from->begin(), from->end());
    all.log_density.insert(all.log_density.end(), m.log_density.begin(), m.log_density.end());
    all.inside.insert(all.inside.end(), m.inside.begin(), m.inside.end());
  }
  return all;
}
}  // namespace

SampleWindowMetrics sample_metrics(Predictor& model, const WindowBatch& batch, int future, const SampleOptions& sampling,
                                   MetricPoint point, const std::function<void(std::int64_t)>& progress) {
  if (sampling.best_of < 1) throw InputError(setting("samples"), fmt::format("the number of samples must be positive, got {}", sampling.best_of));
  if (sampling.kde_windows < 0)
    throw InputError(setting("kde-windows"), fmt::format("must not be negative, got {}", sampling.kde_windows));
  SampleMetricOptions o = sampling.metrics;
  o.point = point;
  const bool stochastic = model.stochastic();
  const int k = stochastic ? std::max(sampling.best_of, sampling.kde_samples) : 1;
  o.best_of = stochastic ? sampling.best_of : 1;
  torch::Generator generator = make_generator(sampling.seed);
  torch::NoGradGuard no_grad;
  const std::vector<std::int64_t> kde = kde_window_sample(batch.size(), sampling);
  // One pass when every window gets the KDE's futures, or when one future has no density anyway.
  if (!stochastic || k < 2 || static_cast<std::int64_t>(kde.size()) == batch.size())
    return sampled_pass(model, batch, future, k, o, sampling, generator, progress);
  // The best-of figures of every window from K futures; the density from the KDE's futures on
  // the sampled windows only.
  SampleWindowMetrics all = sampled_pass(model, batch, future, sampling.best_of, o, sampling, generator, progress);
  const std::size_t D = static_cast<std::size_t>(future), L = o.levels.size();
  all.samples = k;
  all.log_density.assign(static_cast<std::size_t>(batch.size()), {});
  all.inside.assign(static_cast<std::size_t>(batch.size()) * D * L, 0);
  const auto index = torch::tensor(kde, torch::kLong);
  const SampleWindowMetrics dense =
      sampled_pass(model, batch.select(index), future, k, o, sampling, generator, progress);
  for (std::size_t s = 0; s < kde.size(); ++s) {
    const auto w = static_cast<std::size_t>(kde[s]);
    all.log_density[w] = dense.log_density[s];
    std::copy_n(dense.inside.begin() + static_cast<std::ptrdiff_t>(s * D * L), D * L,
                all.inside.begin() + static_cast<std::ptrdiff_t>(w * D * L));
  }
  return all;
}

EvaluationTable evaluate(const std::vector<ModelRuns>& models, const WindowBatch& batch, const WindowSpec& spec,
                         const std::string& dataset, MetricPoint point, std::int64_t chunk, const SampleOptions& sampling) {
  if (batch.size() == 0) throw InputError(dataset, "no test windows to evaluate (tracks shorter than past + future frames?)");
  EvaluationTable table;
  table.dataset = dataset;
  table.spec = spec;
  table.point = point;
  table.sampling = sampling;
  table.windows = static_cast<std::size_t>(batch.size());
  table.easy = easy_mask(batch, spec.future, &table.easy_threshold, point);
  const std::vector<bool>& easy = table.easy;
  std::vector<bool> hard(easy.size());
  for (std::size_t i = 0; i < easy.size(); ++i) hard[i] = !easy[i];
  for (bool e : easy) (e ? table.easy_count : table.challenging_count)++;
  // Counted in futures decoded: a sampling model's KDE draws thousands per window.
  std::int64_t total = 0;
  for (const auto& m : models)
    for (Predictor* p : m.runs)
      total += batch.size() + (sampling.best_of > 0 ? sampled_futures(p->stochastic(), batch.size(), sampling) : 0);
  Progress bar("evaluate", total, "futures");
  for (const ModelRuns& group : models) {
    if (group.runs.empty()) throw std::invalid_argument("evaluate: a row without runs");
    ModelResult row;
    row.model = group.name.empty() ? group.runs.front()->name() : group.name;
    std::vector<MetricSummary> e, c, a;
    std::vector<SampleSummary> se, sc, sa;
    for (Predictor* model : group.runs) {
      if (model->uses_flow() && !batch.has_flow())
        throw InputError(dataset, model->name() + " needs flow features (O), but the data has none");
      if (model->uses_ego() && !batch.has_ego())
        throw InputError(dataset, model->name() + " needs ego-motion (E), but the data has none");
      torch::NoGradGuard no_grad;
      throw_if_stop_requested(fmt::format("evaluation stopped before {}; nothing written", model->name()));
      bar.set_status(model->name());
      const auto predicted = predict_in_chunks(*model, batch, spec.future, chunk);
      bar.advance(batch.size(), model->name());
      if (!torch::isfinite(predicted).all().item<bool>())
        throw InputError(dataset, model->name() + " predicted a NaN or infinite box");
      const auto m = compute_metrics(predicted, batch.future_boxes, point);
      e.push_back(summarize(m, easy));
      c.push_back(summarize(m, hard));
      a.push_back(summarize(m));
      row.run_fde.push_back(m.fde);
      if (group.runs.size() > 1) row.runs.push_back({model->name(), e.back(), c.back(), a.back(), {}, {}, {}, {}, {}, {}});
      if (sampling.best_of > 0) {
        const SampleWindowMetrics sm = sample_metrics(*model, batch, spec.future, sampling, point,
                                                      [&](std::int64_t n) { bar.advance(n, model->name()); });
        se.push_back(summarize(sm, easy));
        sc.push_back(summarize(sm, hard));
        sa.push_back(summarize(sm));
      }
    }
    mean_and_std(e, row.easy, row.easy_std);
    mean_and_std(c, row.challenging, row.challenging_std);
    mean_and_std(a, row.all, row.all_std);
    if (sampling.best_of > 0) {
      SampledResult r;
      mean_and_std(se, r.easy, r.easy_std);
      mean_and_std(sc, r.challenging, r.challenging_std);
      mean_and_std(sa, r.all, r.all_std);
      if (group.runs.size() > 1)
        for (std::size_t i = 0; i < sa.size(); ++i) r.runs.push_back({se[i], sc[i], sa[i], {}, {}, {}, {}});
      row.sampled = std::move(r);
    }
    table.rows.push_back(std::move(row));
  }
  bar.finish();
  return table;
}

bool EvaluationTable::has_densities() const {
  for (const auto& r : rows)
    if (r.sampled && r.sampled->all.count > 0 && std::isfinite(r.sampled->all.kde_nll)) return true;
  return false;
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
  out.lower = quantile(stats, 0.025);
  out.upper = quantile(stats, 0.975);
  return out;
}

nlohmann::json FdeComparison::to_json() const {
  return {{"model", model},         {"reference", reference}, {"case", which},        {"windows", windows},
          {"groups", groups},       {"fde_difference", difference}, {"ci95", {lower, upper}},
          {"replicates", replicates}};
}

namespace {
// The table of sampled futures (format_text()): one line per model and case.
std::string format_sampled_text(const EvaluationTable& t, std::size_t name_w) {
  const int K = t.sampling.best_of, N = std::max(K, t.sampling.kde_samples);
  std::string out = fmt::format(
      "\nSampled futures: best of K = {} (a deterministic model: its one prediction, best of 1), px at the boxes' {};\n"
      "1 sample: the mean FDE of one future drawn at random; KDE-NLL of the true point under a Gaussian KDE of {} "
      "futures\n(Scott's bandwidth, log density clipped at -20; nats); in 50% / 90%: the share of true points inside the "
      "predicted\nhighest-density regions at the last step ({} frames ahead); sampling seed {}\n",
      K, t.point == MetricPoint::TopLeft ? "top-left corners" : "centres", N, t.spec.future, t.sampling.seed);
  const auto kde = static_cast<std::int64_t>(kde_window_sample(static_cast<std::int64_t>(t.windows), t.sampling).size());
  if (kde < static_cast<std::int64_t>(t.windows))
    out += fmt::format("KDE-NLL and the regions on a random {} of the {} windows (--kde-windows); the best-of figures "
                       "on all of them, from K futures each\n",
                       kde, t.windows);
  out += "\n";
  const std::size_t w = std::max<std::size_t>(name_w, 12);
  const int cw = 13;
  out += fmt::format("{:<{}} | {:<11} | {:^{}} | {:^{}} | {:^{}} | {:^{}} | {:^{}} | {:^{}}\n", "Model", w, "Case",
                     fmt::format("minADE@{}", K), cw, fmt::format("minFDE@{}", K), cw, "FDE 1 sample", cw, "KDE-NLL", cw,
                     "in 50%", cw, "in 90%", cw);
  out += std::string(w + 17 + 6 * (static_cast<std::size_t>(cw) + 3), '-') + "\n";
  for (const auto& r : t.rows) {
    if (!r.sampled) continue;
    const bool spread = r.run_fde.size() > 1;
    auto cell = [&](double v, double sd) {
      if (!std::isfinite(v)) return std::string("-");
      return spread ? fmt::format("{:.2f}±{:.2f}", v, sd) : fmt::format("{:.2f}", v);
    };
    const std::string name = spread ? fmt::format("{} (x{})", r.model, r.run_fde.size()) : r.model;
    const SampledResult& s = *r.sampled;
    for (const auto& [which, m, sd] : {std::tuple{"easy", &s.easy, &s.easy_std},
                                       std::tuple{"challenging", &s.challenging, &s.challenging_std},
                                       std::tuple{"all", &s.all, &s.all_std}}) {
      if (m->count == 0) continue;
      auto cov = [&](double level) { return cell(m->coverage_at(level, -1), sd->coverage_at(level, -1)); };
      out += fmt::format("{:<{}} | {:<11} | {:^{}} | {:^{}} | {:^{}} | {:^{}} | {:^{}} | {:^{}}\n",
                         std::string(which) == "easy" ? name : "", w, which, cell(m->min_ade, sd->min_ade), cw,
                         cell(m->min_fde, sd->min_fde), cw, cell(m->mean_fde, sd->mean_fde), cw,
                         cell(m->kde_nll, sd->kde_nll), cw, cov(0.5), cw, cov(0.9), cw);
    }
  }
  return out;
}
}  // namespace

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
  if (sampling.best_of > 0) out += format_sampled_text(*this, name_w);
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
  auto sample_summary = [&](const SampleSummary& s) {
    json coverage = json::array();
    for (const auto& level : s.coverage) {
      json steps = json::array();
      for (double v : level) steps.push_back(num(v));
      coverage.push_back(steps);
    }
    json step_nll = json::array();
    for (double v : s.step_nll) step_nll.push_back(num(v));
    return json{{"count", s.count},         {"density_count", s.density_count}, {"min_ade", num(s.min_ade)},   {"min_fde", num(s.min_fde)},
                {"mean_ade", num(s.mean_ade)}, {"mean_fde", num(s.mean_fde)}, {"kde_nll", num(s.kde_nll)},
                {"step_nll", step_nll},     {"levels", s.levels},          {"coverage", coverage},
                {"coverage_50_last", num(s.coverage_at(0.5, -1))}, {"coverage_90_last", num(s.coverage_at(0.9, -1))}};
  };
  auto cases = [&](const SampleSummary& e, const SampleSummary& c, const SampleSummary& a) {
    return json{{"easy", sample_summary(e)}, {"challenging", sample_summary(c)}, {"all", sample_summary(a)}};
  };
  auto sampled_json = [&](const SampledResult& r) {
    json j = cases(r.easy, r.challenging, r.all);
    j["best_of"] = r.all.best_of;
    j["samples"] = r.all.samples;
    if (!r.runs.empty()) {
      j["std"] = cases(r.easy_std, r.challenging_std, r.all_std);
      json runs = json::array();
      for (const auto& run : r.runs) runs.push_back(cases(run.easy, run.challenging, run.all));
      j["per_run"] = runs;
    }
    return j;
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
    if (r.sampled) row["sampled"] = sampled_json(*r.sampled);
    rows_json.push_back(row);
  }
  json comparisons_json = json::array();
  for (const auto& c : comparisons) comparisons_json.push_back(c.to_json());
  json out{{"dataset", dataset}, {"past", spec.past}, {"future", spec.future}, {"stride", spec.stride},
          {"point", to_string(point)}, {"windows", windows}, {"easy_threshold_px", easy_threshold}, {"easy_windows", easy_count},
          {"challenging_windows", challenging_count}, {"rows", rows_json}, {"comparisons", comparisons_json}};
  if (sampling.best_of > 0)
    out["sampling"] = {{"best_of", sampling.best_of}, {"kde_samples", sampling.kde_samples},
                       {"kde_windows", sampling.kde_windows}, {"seed", sampling.seed},
                       {"hdr_points", sampling.metrics.hdr_points}, {"levels", sampling.metrics.levels}};
  return out;
}

}  // namespace fvl

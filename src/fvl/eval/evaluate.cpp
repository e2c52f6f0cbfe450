#include "fvl/eval/evaluate.hpp"

#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/models/baselines.hpp"

namespace fvl {

std::vector<bool> easy_mask(const WindowBatch& batch, int future, double* threshold) {
  ConstAccelBaseline ca;
  const auto m = compute_metrics(ca.predict(batch, future), batch.future_boxes);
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

EvaluationTable evaluate(const std::vector<Predictor*>& models, const WindowBatch& batch, const WindowSpec& spec,
                         const std::string& dataset, std::int64_t chunk) {
  if (batch.size() == 0) throw InputError(dataset, "no test windows to evaluate (tracks shorter than past + future frames?)");
  EvaluationTable table;
  table.dataset = dataset;
  table.spec = spec;
  table.windows = static_cast<std::size_t>(batch.size());
  const auto easy = easy_mask(batch, spec.future, &table.easy_threshold);
  std::vector<bool> hard(easy.size());
  for (std::size_t i = 0; i < easy.size(); ++i) hard[i] = !easy[i];
  for (bool e : easy) (e ? table.easy_count : table.challenging_count)++;
  ProgressBar bar("evaluate", static_cast<std::int64_t>(models.size()), "models");
  for (Predictor* model : models) {
    if (model->uses_flow() && !batch.has_flow())
      throw InputError(dataset, model->name() + " needs flow features (O), but the data has none");
    if (model->uses_ego() && !batch.has_ego())
      throw InputError(dataset, model->name() + " needs ego-motion (E), but the data has none");
    torch::NoGradGuard no_grad;
    const auto predicted = predict_in_chunks(*model, batch, spec.future, chunk);
    if (!torch::isfinite(predicted).all().item<bool>())
      throw InputError(dataset, model->name() + " predicted a NaN or infinite box");
    const auto m = compute_metrics(predicted, batch.future_boxes);
    table.rows.push_back({model->name(), summarize(m, easy), summarize(m, hard), summarize(m)});
    bar.advance(1, model->name());
  }
  bar.finish();
  return table;
}

std::string EvaluationTable::format_text() const {
  auto cell = [](const MetricSummary& s) {
    if (s.count == 0) return std::string("-");
    return fmt::format("{:.2f} / {:.2f} / {:.2f}", s.fde, s.ade, s.fiou);
  };
  std::size_t name_w = 10;
  for (const auto& r : rows) name_w = std::max(name_w, r.model.size());
  std::string out;
  out += fmt::format("{}: {} test windows of {} past + {} future frames (stride {})\n", dataset, windows, spec.past, spec.future, spec.stride);
  out += fmt::format("easy: ConstAccel FDE < {:.2f} px (its mean): {} windows; challenging: {} windows\n", easy_threshold, easy_count, challenging_count);
  out += "metrics FDE / ADE in pixels, FIOU in [0, 1]\n\n";
  const std::string header = fmt::format("{:<{}} | {:^24} | {:^24} | {:^24}\n", "Model", name_w, "Easy Cases", "Challenging Cases", "All Cases");
  out += header;
  out += fmt::format("{:<{}} | {:^24} | {:^24} | {:^24}\n", "", name_w, "FDE / ADE / FIOU", "FDE / ADE / FIOU", "FDE / ADE / FIOU");
  out += std::string(header.size() - 1, '-') + "\n";
  for (const auto& r : rows)
    out += fmt::format("{:<{}} | {:^24} | {:^24} | {:^24}\n", r.model, name_w, cell(r.easy), cell(r.challenging), cell(r.all));
  return out;
}

nlohmann::json EvaluationTable::to_json() const {
  using nlohmann::json;
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  auto summary = [&](const MetricSummary& s) {
    return json{{"fde", num(s.fde)}, {"ade", num(s.ade)}, {"fiou", num(s.fiou)}, {"count", s.count},
                {"step_de", s.step_de}, {"step_iou", s.step_iou}};
  };
  json rows_json = json::array();
  for (const auto& r : rows)
    rows_json.push_back({{"model", r.model}, {"easy", summary(r.easy)}, {"challenging", summary(r.challenging)}, {"all", summary(r.all)}});
  return {{"dataset", dataset}, {"past", spec.past}, {"future", spec.future}, {"stride", spec.stride},
          {"windows", windows}, {"easy_threshold_px", easy_threshold}, {"easy_windows", easy_count},
          {"challenging_windows", challenging_count}, {"rows", rows_json}};
}

}  // namespace fvl

#include "fvl/eval/plots.hpp"

#include <cmath>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/plot/plot.hpp"

namespace fvl {

namespace fs = std::filesystem;

namespace {

using Case = EvalCase;

const MetricSummary& summary_of(const ModelResult& r, Case c) {
  return c == Case::Easy ? r.easy : c == Case::Challenging ? r.challenging : r.all;
}

std::string case_text(const EvaluationTable& t, Case c) {
  switch (c) {
    case Case::Easy: return fmt::format("easy cases ({} windows, ConstAccel FDE < {:.1f} px)", t.easy_count, t.easy_threshold);
    case Case::Challenging: return fmt::format("challenging cases ({} windows)", t.challenging_count);
    case Case::All: return fmt::format("all {} test windows", t.windows);
  }
  return "";
}

}  // namespace

plot::Figure horizon_figure(const EvaluationTable& t, Case c, bool iou, double fps) {
  const bool corner = t.point == MetricPoint::TopLeft;
  plot::Figure fig(fmt::format("{} against the horizon, {}", iou ? "Box IoU" : corner ? "Top-left corner error" : "Centre error",
                               case_text(t, c)),
                   fmt::format("horizon (s, {} frames at {:g} fps)", t.spec.future, fps),
                   iou ? "mean IoU with the true box" : corner ? "mean top-left corner error (px)" : "mean centre error (px)");
  for (std::size_t m = 0; m < t.rows.size(); ++m) {
    const auto& s = summary_of(t.rows[m], c);
    const auto& v = iou ? s.step_iou : s.step_de;
    if (s.count == 0 || v.empty()) continue;
    std::vector<double> x(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) x[i] = double(i + 1) / fps;
    fig.line(t.rows[m].model, x, v, plot::palette(m), true, plot::dash_for(m));
  }
  return fig;
}

plot::Figure reliability_figure(const std::vector<ReliabilitySeries>& models, const std::vector<int>& steps,
                                const std::string& cases, double fps) {
  if (!(fps > 0)) throw InputError(setting("fps"), fmt::format("the frame rate must be positive, got {}", fps));
  plot::Figure fig(fmt::format("Calibration of the predicted regions, {}", cases),
                   "nominal probability of the highest-density region",
                   "share of true positions inside");
  fig.line("ideal", {0, 1}, {0, 1}, plot::Color{150, 150, 150}, false, plot::Dash::Dotted);
  std::size_t drawn = 0;
  for (std::size_t m = 0; m < models.size(); ++m) {
    const SampleSummary& s = models[m].summary;
    if (s.density_count == 0 || s.coverage.empty() || s.coverage.front().empty()) continue;
    const int D = static_cast<int>(s.coverage.front().size());
    for (int step : steps) {
      if (step < 0 || step >= D) throw InputError("reliability diagram", fmt::format("no horizon step {} of {}", step + 1, D));
      std::vector<double> y;
      for (const auto& level : s.coverage) y.push_back(level[static_cast<std::size_t>(step)]);
      fig.line(fmt::format("{} at {:g} s", models[m].model, double(step + 1) / fps), s.levels, y, plot::palette(drawn), true,
               step == D - 1 ? plot::Dash::Solid : plot::Dash::Dashed);
    }
    ++drawn;
  }
  if (drawn == 0) throw InputError("reliability diagram", "no model with sampled futures (a density needs 2 samples or more)");
  return fig;
}

plot::Figure reliability_figure(const EvaluationTable& t, double fps) {
  std::vector<ReliabilitySeries> series;
  for (const auto& r : t.rows)
    if (r.sampled) series.push_back({r.model, r.sampled->all});
  const int half = static_cast<int>(std::lround(0.5 * fps)) - 1, last = t.spec.future - 1;
  std::vector<int> steps;
  if (half >= 0 && half < last) steps.push_back(half);
  steps.push_back(last);
  return reliability_figure(series, steps, case_text(t, Case::All), fps);
}

void save_table_picture(const EvaluationTable& t, const fs::path& path) {
  std::vector<std::string> header{"Model"};
  for (const char* c : {"Easy", "Challenging", "All"})
    for (const char* m : {"FDE", "ADE", "FIOU"}) header.push_back(fmt::format("{} {}", c, m));
  std::vector<std::vector<std::string>> rows;
  auto num = [](double v, int decimals) { return std::isfinite(v) ? fmt::format("{:.{}f}", v, decimals) : std::string("-"); };
  for (const auto& r : t.rows) {
    std::vector<std::string> row{r.model};
    for (const MetricSummary* s : {&r.easy, &r.challenging, &r.all}) {
      row.push_back(s->count ? num(s->fde, 2) : "-");
      row.push_back(s->count ? num(s->ade, 2) : "-");
      row.push_back(s->count ? num(s->fiou, 3) : "-");
    }
    rows.push_back(std::move(row));
  }
  const std::string title = fmt::format(
      "Table II layout: {} test windows ({} easy, {} challenging: ConstAccel FDE < {:.1f} px); FDE / ADE px, FIOU",
      t.windows, t.easy_count, t.challenging_count, t.easy_threshold);
  plot::save_table(path, title, header, rows);
}

std::vector<fs::path> write_evaluation_plots(const EvaluationTable& t, const fs::path& dir, double fps) {
  if (!(fps > 0)) throw InputError(setting("fps"), fmt::format("the frame rate must be positive, got {}", fps));
  if (t.rows.empty()) throw InputError(dir.string(), "no models in the evaluation: nothing to plot");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError(dir.string(), "cannot create the folder: " + ec.message());
  std::vector<fs::path> written;
  // Each picture as PNG (to look at) and SVG (to put in a paper).
  auto save = [&](const plot::Figure& f, const std::string& name) {
    for (const char* ext : {".png", ".svg"}) {
      f.save(dir / (name + ext));
      written.push_back(dir / (name + ext));
    }
  };
  save(horizon_figure(t, Case::All, false, fps), "horizon_error");
  if (t.easy_count) save(horizon_figure(t, Case::Easy, false, fps), "horizon_error_easy");
  if (t.challenging_count) save(horizon_figure(t, Case::Challenging, false, fps), "horizon_error_challenging");
  save(horizon_figure(t, Case::All, true, fps), "horizon_iou");
  if (t.has_densities()) save(reliability_figure(t, fps), "reliability");
  for (const char* ext : {".png", ".svg"}) {
    save_table_picture(t, dir / (std::string("table") + ext));
    written.push_back(dir / (std::string("table") + ext));
  }
  return written;
}

}  // namespace fvl

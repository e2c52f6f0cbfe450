#pragma once
// The pictures of an evaluation (`fvl eval --plots DIR`): how the error grows with the horizon
// for every model, and Table II itself, from the figures EvaluationTable already holds (the mean
// centre error and IoU per horizon step, MetricSummary::step_de / step_iou).
//
//   DIR/horizon_error.png              mean centre error (px) at t0 + i, all test windows, one line per model
//   DIR/horizon_error_easy.png         the same on the easy windows (left out when there are none)
//   DIR/horizon_error_challenging.png  the same on the challenging windows (left out when there are none)
//   DIR/horizon_iou.png                mean IoU at t0 + i, all test windows
//   DIR/table.png                      Table II: FDE / ADE / FIOU on easy, challenging and all cases
//   DIR/reliability.png                with sampled futures of a stochastic model (fvl eval --samples):
//                                      the calibration of its predicted regions at 0.5 s and at the last step
// each also as .svg beside it.
//
// The last point of each error line is the model's FDE, and the mean of a line its ADE.

#include <filesystem>
#include <vector>

#include "fvl/plot/plot.hpp"
#include "fvl/eval/evaluate.hpp"
#include "fvl/eval/multimodal.hpp"

namespace fvl {

/// Which windows of Table II a picture shows.
enum class EvalCase { Easy, Challenging, All };

/// Mean centre error (or, with `iou`, mean IoU) against the horizon i / fps, i = 1 .. delta, one
/// line with markers per model in palette order; models without windows in the case are left out.
plot::Figure horizon_figure(const EvaluationTable& table, EvalCase which, bool iou, double fps = 10);

/// Writes the pictures above into `dir` (created), each atomically, PNG and SVG; returns their paths. `fps`
/// turns horizon steps into seconds on the x axis.
std::vector<std::filesystem::path> write_evaluation_plots(const EvaluationTable& table,
                                                          const std::filesystem::path& dir, double fps = 10);

/// A model's sampled futures in a reliability diagram: its name and the summary of its samples.
struct ReliabilitySeries {
  std::string model;
  SampleSummary summary;
};
/// The reliability diagram of the highest-density regions (multimodal.hpp): the observed share of
/// true points inside the region against its nominal probability, for each model at each of
/// `steps` (0-based horizon steps; one line each, solid for the last step, dashed for earlier
/// ones), beside the diagonal of perfect calibration. Series without density figures are left
/// out; an InputError when none is left.
plot::Figure reliability_figure(const std::vector<ReliabilitySeries>& models, const std::vector<int>& steps,
                                const std::string& cases, double fps = 10);

/// The reliability diagram of a table's rows with sampled densities, all windows, at half a second
/// (when the horizon reaches beyond it) and at the last step.
plot::Figure reliability_figure(const EvaluationTable& table, double fps = 10);

/// Table II as a picture (PNG or SVG by extension): a row per model; FDE, ADE, FIOU per case.
void save_table_picture(const EvaluationTable& table, const std::filesystem::path& path);

}  // namespace fvl

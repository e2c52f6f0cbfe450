#pragma once
// The paper's metrics (Experiments, "Evaluation Metrics"), per window, on boxes in pixels:
//   FDE  = || c(Yhat_{t0+delta}) - c(Y_{t0+delta}) ||          final displacement of box centres
//   ADE  = mean_i || c(Yhat_{t0+i}) - c(Y_{t0+i}) ||, i = 1..delta
//   FIOU = IoU(Yhat_{t0+delta}, Y_{t0+delta})                  final box overlap
// c() is the box centre, fvl's default and the paper's "location". The authors' released code
// (MoonBlvd/fvl-ICRA2019, utils/training_utils*.py, TestCallbacks) measures FDE and ADE at the
// boxes' top-left corners instead (the centre version commented out); MetricPoint::TopLeft is
// that, c(Y) = (cx - w/2, cy - h/2), for comparing with the paper's tables. FIOU is the same
// either way.

#include <string>
#include <vector>

#include <torch/types.h>

namespace fvl {

struct WindowMetrics {
  std::vector<double> fde, ade, fiou;        ///< one per window
  std::vector<std::vector<double>> step_de;  ///< [window][i]: centre error at t0+1+i
  std::vector<std::vector<double>> step_iou; ///< [window][i]: IoU at t0+1+i
  std::size_t size() const { return fde.size(); }
};

/// The point of a box whose displacement FDE and ADE measure.
enum class MetricPoint { Centre, TopLeft };
/// "centre" or "top-left"; InputError naming `where` otherwise.
MetricPoint parse_metric_point(const std::string& s, const std::string& where);
const char* to_string(MetricPoint p);

/// Metrics of predicted against true future boxes, both [B, delta, 4] cx, cy, w, h pixels.
WindowMetrics compute_metrics(const torch::Tensor& predicted, const torch::Tensor& truth,
                              MetricPoint point = MetricPoint::Centre);

/// Means over the windows selected by `mask` (all when empty); NaN when no window is selected.
struct MetricSummary {
  double fde = 0, ade = 0, fiou = 0;
  std::vector<double> step_de, step_iou;  ///< mean error / IoU per horizon step
  std::size_t count = 0;
};
MetricSummary summarize(const WindowMetrics& m, const std::vector<bool>& mask = {});

}  // namespace fvl

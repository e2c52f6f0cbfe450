#pragma once
// The paper's metrics (Experiments, "Evaluation Metrics"), per window, on boxes in pixels:
//   FDE  = || c(Yhat_{t0+delta}) - c(Y_{t0+delta}) ||          final displacement of box centres
//   ADE  = mean_i || c(Yhat_{t0+i}) - c(Y_{t0+i}) ||, i = 1..delta
//   FIOU = IoU(Yhat_{t0+delta}, Y_{t0+delta})                  final box overlap

#include <vector>

#include <torch/types.h>

namespace fvl {

struct WindowMetrics {
  std::vector<double> fde, ade, fiou;        ///< one per window
  std::vector<std::vector<double>> step_de;  ///< [window][i]: centre error at t0+1+i
  std::vector<std::vector<double>> step_iou; ///< [window][i]: IoU at t0+1+i
  std::size_t size() const { return fde.size(); }
};

/// Metrics of predicted against true future boxes, both [B, delta, 4] cx, cy, w, h pixels.
WindowMetrics compute_metrics(const torch::Tensor& predicted, const torch::Tensor& truth);

/// Means over the windows selected by `mask` (all when empty); NaN when no window is selected.
struct MetricSummary {
  double fde = 0, ade = 0, fiou = 0;
  std::vector<double> step_de, step_iou;  ///< mean error / IoU per horizon step
  std::size_t count = 0;
};
MetricSummary summarize(const WindowMetrics& m, const std::vector<bool>& mask = {});

}  // namespace fvl

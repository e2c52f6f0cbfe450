#include "fvl/eval/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/geometry/box.hpp"

namespace fvl {

MetricPoint parse_metric_point(const std::string& s, const std::string& where) {
  if (s == "centre") return MetricPoint::Centre;
  if (s == "top-left") return MetricPoint::TopLeft;
  throw InputError(where, "expected centre or top-left, got '" + s + "'");
}

const char* to_string(MetricPoint p) { return p == MetricPoint::TopLeft ? "top-left" : "centre"; }

WindowMetrics compute_metrics(const torch::Tensor& predicted, const torch::Tensor& truth, MetricPoint point) {
  if (predicted.sizes() != truth.sizes() || predicted.dim() != 3 || predicted.size(2) != 4)
    throw InputError("", "predicted and true boxes must both be [B, delta, 4]");
  const auto p = predicted.to(torch::kFloat64).contiguous(), t = truth.to(torch::kFloat64).contiguous();
  const auto B = p.size(0), D = p.size(1);
  const double* P = p.data_ptr<double>();
  const double* T = t.data_ptr<double>();
  WindowMetrics m;
  m.fde.resize(B);
  m.ade.resize(B);
  m.fiou.resize(B);
  m.step_de.assign(B, std::vector<double>(D));
  m.step_iou.assign(B, std::vector<double>(D));
  for (std::int64_t b = 0; b < B; ++b) {
    double sum = 0;
    for (std::int64_t i = 0; i < D; ++i) {
      const double* pb = P + (b * D + i) * 4;
      const double* tb = T + (b * D + i) * 4;
      const Box pbox{pb[0], pb[1], pb[2], pb[3]}, tbox{tb[0], tb[1], tb[2], tb[3]};
      const double de = point == MetricPoint::Centre
                            ? center_distance(pbox, tbox)
                            : std::hypot(pbox.x1() - tbox.x1(), pbox.y1() - tbox.y1());
      m.step_de[b][i] = de;
      m.step_iou[b][i] = iou(pbox, tbox);
      sum += de;
    }
    m.ade[b] = sum / static_cast<double>(D);
    m.fde[b] = m.step_de[b][D - 1];
    m.fiou[b] = m.step_iou[b][D - 1];
  }
  return m;
}

MetricSummary summarize(const WindowMetrics& m, const std::vector<bool>& mask) {
  MetricSummary s;
  const std::size_t D = m.size() ? m.step_de[0].size() : 0;
  s.step_de.assign(D, 0.0);
  s.step_iou.assign(D, 0.0);
  for (std::size_t b = 0; b < m.size(); ++b) {
    if (!mask.empty() && !mask[b]) continue;
    ++s.count;
    s.fde += m.fde[b];
    s.ade += m.ade[b];
    s.fiou += m.fiou[b];
    for (std::size_t i = 0; i < D; ++i) {
      s.step_de[i] += m.step_de[b][i];
      s.step_iou[i] += m.step_iou[b][i];
    }
  }
  if (s.count == 0) {
    s.fde = s.ade = s.fiou = std::numeric_limits<double>::quiet_NaN();
  } else {
    const double n = static_cast<double>(s.count);
    s.fde /= n;
    s.ade /= n;
    s.fiou /= n;
    for (std::size_t i = 0; i < D; ++i) {
      s.step_de[i] /= n;
      s.step_iou[i] /= n;
    }
  }
  return s;
}

}  // namespace fvl

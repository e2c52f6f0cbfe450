#include "fvl/eval/multimodal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <ATen/Parallel.h>
#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/quantile.hpp"
#include "fvl/kernels/fast_math.hpp"

namespace fvl {

namespace {

constexpr const char* kWhere = "sample metrics";

// The point of each box the figures measure: [..., 4] -> [..., 2].
torch::Tensor points(const torch::Tensor& boxes, MetricPoint point) {
  auto c = boxes.narrow(-1, 0, 2);
  return point == MetricPoint::TopLeft ? c - boxes.narrow(-1, 2, 2) * 0.5 : c;
}

// The Gaussian KDE of one window's samples at one step, with Scott's bandwidth (the kernel
// covariance, floored on the diagonal). Points are float and centred on the samples' mean; the
// kernel sum runs through fast::exp so that the compiler vectorises it (2,000 samples at 200
// points per window and step are 4 x 10^5 kernels).
class Kde {
 public:
  Kde(std::vector<float> x, std::vector<float> y, double min_bandwidth) : x_(std::move(x)), y_(std::move(y)), e_(x_.size()) {
    const auto n = static_cast<double>(x_.size());
    double mx = 0, my = 0;
    for (std::size_t k = 0; k < x_.size(); ++k) {
      mx += x_[k];
      my += y_[k];
    }
    mx /= n;
    my /= n;
    double sxx = 0, syy = 0, sxy = 0;
    for (std::size_t k = 0; k < x_.size(); ++k) {
      const double u = x_[k] - mx, v = y_[k] - my;
      sxx += u * u;
      syy += v * v;
      sxy += u * v;
    }
    // Sample covariance (n - 1), times Scott's factor squared n^(-2/(d+4)), d = 2.
    const double scale = std::pow(n, -1.0 / 3.0) / (n - 1), floor = min_bandwidth * min_bandwidth;
    const double a = sxx * scale + floor, d = syy * scale + floor, c = sxy * scale;
    const double det = a * d - c * c;
    // -1/2 (y - x)^T H^-1 (y - x), H^-1 = [[d, -c], [-c, a]] / det.
    qa_ = static_cast<float>(-0.5 * d / det);
    qb_ = static_cast<float>(c / det);
    qc_ = static_cast<float>(-0.5 * a / det);
    log_norm_ = -std::log(2 * std::numbers::pi) - 0.5 * std::log(det) - std::log(n);
    mx_ = static_cast<float>(mx);
    my_ = static_cast<float>(my);
    for (std::size_t k = 0; k < x_.size(); ++k) {
      x_[k] -= mx_;
      y_[k] -= my_;
    }
  }

  /// log f at (px, py). Every exponent is <= 0, so no term overflows; one below -87 counts as
  /// e^-87, which the floor on the bandwidth keeps far below the clip of -20.
  double log_density(float px, float py) {
    px -= mx_;
    py -= my_;
    const std::size_t n = x_.size();
    const float* x = x_.data();
    const float* y = y_.data();
    float* e = e_.data();
    for (std::size_t k = 0; k < n; ++k) {
      const float dx = px - x[k], dy = py - y[k];
      e[k] = fast::exp(qa_ * dx * dx + qb_ * dx * dy + qc_ * dy * dy);
    }
    double sum = 0;
    for (std::size_t k = 0; k < n; ++k) sum += e[k];
    return log_norm_ + std::log(sum);
  }
  float x(std::size_t k) const { return x_[k] + mx_; }
  float y(std::size_t k) const { return y_[k] + my_; }

 private:
  std::vector<float> x_, y_, e_;
  float qa_ = 0, qb_ = 0, qc_ = 0, mx_ = 0, my_ = 0;
  double log_norm_ = 0;
};

double nan() { return std::numeric_limits<double>::quiet_NaN(); }

}  // namespace

SampleWindowMetrics compute_sample_metrics(const torch::Tensor& samples, const torch::Tensor& truth,
                                           const SampleMetricOptions& options) {
  if (samples.dim() != 4 || samples.size(3) != 4 || truth.dim() != 3 || samples.size(1) != truth.size(0) ||
      samples.size(2) != truth.size(1) || truth.size(2) != 4)
    throw InputError(kWhere, fmt::format("samples must be [K, B, delta, 4] and the truth [B, delta, 4], got {} and {}",
                                         fmt::join(samples.sizes(), "x"), fmt::join(truth.sizes(), "x")));
  const auto K = samples.size(0), B = truth.size(0), D = truth.size(1);
  if (K < 1 || D < 1) throw InputError(kWhere, "no samples or no future steps");
  if (options.best_of < 0 || options.best_of > K)
    throw InputError(kWhere, fmt::format("best of {} of {} samples", options.best_of, K));
  if (options.hdr_points < 0) throw InputError(kWhere, "hdr_points must not be negative");
  for (double p : options.levels)
    if (!(p > 0 && p < 1)) throw InputError(kWhere, fmt::format("region probability {} is not in (0, 1)", p));
  if (!(options.min_bandwidth_px > 0)) throw InputError(kWhere, "min_bandwidth_px must be positive");
  if (!torch::isfinite(samples).all().item<bool>() || !torch::isfinite(truth).all().item<bool>())
    throw InputError(kWhere, "a NaN or infinite box among the samples or the truth");

  torch::NoGradGuard no_grad;
  const auto P = points(samples.to(torch::kFloat64), options.point);  // [K, B, D, 2]
  const auto T = points(truth.to(torch::kFloat64), options.point);    // [B, D, 2]
  SampleWindowMetrics m;
  m.samples = static_cast<int>(K);
  m.best_of = options.best_of > 0 ? options.best_of : static_cast<int>(K);
  m.levels = options.levels;
  // Displacement of every sample at every step, [K, B, D].
  const auto err = (P - T.unsqueeze(0)).pow(2).sum(3).sqrt();
  const auto ade = err.mean(2), fde = err.select(2, D - 1);  // [K, B]
  auto to_vector = [](const torch::Tensor& t) {
    const auto c = t.contiguous();
    return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
  };
  m.min_ade = to_vector(std::get<0>(ade.narrow(0, 0, m.best_of).min(0)));
  m.min_fde = to_vector(std::get<0>(fde.narrow(0, 0, m.best_of).min(0)));
  m.mean_ade = to_vector(ade.mean(0));
  m.mean_fde = to_vector(fde.mean(0));
  if (K < 2) return m;

  const std::size_t L = options.levels.size();
  const std::size_t Q = options.hdr_points > 0 ? std::min<std::size_t>(options.hdr_points, K) : K;
  m.log_density.assign(static_cast<std::size_t>(B), std::vector<double>(static_cast<std::size_t>(D)));
  m.inside.assign(static_cast<std::size_t>(B * D) * L, 0);
  const auto Pc = P.contiguous(), Tc = T.contiguous();
  const double* ps = Pc.data_ptr<double>();  // [K, B, D, 2]
  const double* ts = Tc.data_ptr<double>();  // [B, D, 2]
  at::parallel_for(0, B, 1, [&](std::int64_t begin, std::int64_t end) {
    std::vector<float> x(K), y(K);
    std::vector<double> at_samples(Q);
    for (std::int64_t b = begin; b < end; ++b) {
      for (std::int64_t i = 0; i < D; ++i) {
        for (std::int64_t k = 0; k < K; ++k) {
          const double* p = ps + ((k * B + b) * D + i) * 2;
          x[k] = static_cast<float>(p[0]);
          y[k] = static_cast<float>(p[1]);
        }
        Kde kde(x, y, options.min_bandwidth_px);
        const double* t = ts + (b * D + i) * 2;
        const double at_truth = kde.log_density(static_cast<float>(t[0]), static_cast<float>(t[1]));
        m.log_density[static_cast<std::size_t>(b)][static_cast<std::size_t>(i)] =
            std::max(at_truth, options.log_density_floor);
        if (L == 0) continue;
        for (std::size_t q = 0; q < Q; ++q) at_samples[q] = kde.log_density(kde.x(q), kde.y(q));
        // The density quantile f_p: the (1 - p) quantile of the densities at the samples (of their
        // logs: the same order statistics).
        std::sort(at_samples.begin(), at_samples.end());
        std::uint8_t* in = m.inside.data() + (static_cast<std::size_t>(b * D + i)) * L;
        for (std::size_t l = 0; l < L; ++l) in[l] = at_truth >= quantile_sorted(at_samples, 1.0 - options.levels[l]);
      }
    }
  });
  return m;
}

SampleSummary summarize(const SampleWindowMetrics& m, const std::vector<bool>& mask) {
  if (!mask.empty() && mask.size() != m.size()) throw std::invalid_argument("summarize: mask of another length");
  SampleSummary s;
  s.samples = m.samples;
  s.best_of = m.best_of;
  s.levels = m.levels;
  // The horizon of the densities: that of any window which has one.
  std::size_t D = 0;
  for (const auto& d : m.log_density) D = std::max(D, d.size());
  const std::size_t L = m.levels.size();
  s.step_nll.assign(D, 0.0);
  s.coverage.assign(L, std::vector<double>(D, 0.0));
  for (std::size_t b = 0; b < m.size(); ++b) {
    if (!mask.empty() && !mask[b]) continue;
    ++s.count;
    s.min_ade += m.min_ade[b];
    s.min_fde += m.min_fde[b];
    s.mean_ade += m.mean_ade[b];
    s.mean_fde += m.mean_fde[b];
    if (D == 0 || m.log_density[b].empty()) continue;
    ++s.density_count;
    for (std::size_t i = 0; i < D; ++i) {
      s.step_nll[i] -= m.log_density[b][i];
      for (std::size_t l = 0; l < L; ++l) s.coverage[l][i] += m.inside[(b * D + i) * L + l];
    }
  }
  if (s.count == 0) {
    s.min_ade = s.min_fde = s.mean_ade = s.mean_fde = s.kde_nll = nan();
    for (auto& v : s.step_nll) v = nan();
    for (auto& level : s.coverage)
      for (auto& v : level) v = nan();
    return s;
  }
  const double n = static_cast<double>(s.count), nd = static_cast<double>(s.density_count);
  s.min_ade /= n;
  s.min_fde /= n;
  s.mean_ade /= n;
  s.mean_fde /= n;
  // A case none of whose windows has a density (a small sample of them): no density figures.
  const bool density = D > 0 && s.density_count > 0;
  s.kde_nll = density ? 0.0 : nan();
  for (std::size_t i = 0; i < D; ++i) {
    s.step_nll[i] = density ? s.step_nll[i] / nd : nan();
    if (density) s.kde_nll += s.step_nll[i] / static_cast<double>(D);
    for (std::size_t l = 0; l < L; ++l) s.coverage[l][i] = density ? s.coverage[l][i] / nd : nan();
  }
  if (!D) s.coverage.assign(L, {});
  return s;
}

double SampleSummary::coverage_at(double level, int step) const {
  for (std::size_t l = 0; l < levels.size(); ++l) {
    if (std::abs(levels[l] - level) > 1e-9 || coverage[l].empty()) continue;
    const int D = static_cast<int>(coverage[l].size());
    const int i = step < 0 ? D + step : step;
    return i >= 0 && i < D ? coverage[l][static_cast<std::size_t>(i)] : nan();
  }
  return nan();
}

}  // namespace fvl

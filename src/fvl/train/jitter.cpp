#include "fvl/train/jitter.hpp"

#include <cmath>
#include <random>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/random.hpp"
#include "fvl/core/setting.hpp"

namespace fvl {
using nlohmann::json;

namespace {
// The jitter's streams apart from the shuffle and the split, which may share the seed: the noise,
// and which windows get it (so the noise of a window does not depend on `share`).
constexpr std::uint64_t kBoxJitterStream = 0x6a69747465725f62ull;
constexpr std::uint64_t kBoxJitterShareStream = 0x6a69747465725f73ull;
}  // namespace

void BoxJitter::check(const std::string& where) const {
  const auto positive = [&](const char* key, double v) {
    if (!std::isfinite(v) || v < 0) throw InputError(where, fmt::format("{} must be a number >= 0, not {}", setting(key), v));
  };
  positive("jitter", centre);
  positive("jitter_size", size);
  positive("jitter_outliers", outliers);
  positive("jitter_outlier_scale", outlier_scale);
  positive("jitter_share", share);
  if (outliers > 1) throw InputError(where, fmt::format("{} is a share of frames, at most 1, not {}", setting("jitter_outliers"), outliers));
  if (share > 1) throw InputError(where, fmt::format("{} is a share of windows, at most 1, not {}", setting("jitter_share"), share));
}

json BoxJitter::to_json() const {
  json j = {{"centre", centre}, {"size", size}, {"outliers", outliers}, {"outlier_scale", outlier_scale}, {"seed", seed}};
  if (share < 1) j["share"] = share;
  return j;
}

BoxJitter BoxJitter::from_json(const json& j, const std::string& where) {
  BoxJitter b;
  try {
    b.centre = j.at("centre").get<double>();
    b.size = j.at("size").get<double>();
    b.outliers = j.at("outliers").get<double>();
    b.outlier_scale = j.at("outlier_scale").get<double>();
    b.seed = j.at("seed").get<std::uint64_t>();
    b.share = j.value("share", 1.0);
  } catch (const json::exception& e) {
    throw InputError(where, std::string("bad box jitter: ") + e.what());
  }
  b.check(where);
  return b;
}

torch::Tensor jitter_boxes(const torch::Tensor& past_boxes, const BoxJitter& jitter, int epoch) {
  if (!jitter.enabled()) return past_boxes;
  TORCH_CHECK(past_boxes.dim() == 3 && past_boxes.size(2) == 4 && past_boxes.scalar_type() == torch::kFloat,
              "jitter_boxes: past boxes must be float [B, tau, 4]");
  torch::Tensor out = past_boxes.contiguous().clone();
  float* b = out.data_ptr<float>();
  const std::int64_t windows = out.size(0), tau = out.size(1);
  const auto stream = [&](std::uint64_t purpose) {
    return std::mt19937_64(mix64(mix64(jitter.seed ^ purpose) + static_cast<std::uint64_t>(epoch)));
  };
  std::mt19937_64 rng = stream(kBoxJitterStream), chosen = stream(kBoxJitterShareStream);
  for (std::int64_t w = 0; w < windows; ++w) {
    const bool perturbed = jitter.share >= 1 || uniform01(chosen) < jitter.share;
    for (std::int64_t f = 0; f < tau; ++f, b += 4) {
      // Five draws per frame whatever the outcome, so a frame's noise does not depend on the others'.
      const double n[4] = {standard_normal(rng), standard_normal(rng), standard_normal(rng), standard_normal(rng)};
      const double k = uniform01(rng) < jitter.outliers ? jitter.outlier_scale : 1.0;
      if (!perturbed) continue;
      const double bw = b[2], bh = b[3];
      b[0] = static_cast<float>(b[0] + k * jitter.centre * bw * n[0]);
      b[1] = static_cast<float>(b[1] + k * jitter.centre * bh * n[1]);
      b[2] = static_cast<float>(bw * std::exp(k * jitter.size * n[2]));
      b[3] = static_cast<float>(bh * std::exp(k * jitter.size * n[3]));
    }
  }
  return out;
}

}  // namespace fvl

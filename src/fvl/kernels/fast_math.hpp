#pragma once
// exp, sigmoid and tanh for the GRU gates, written so that the compiler vectorises a loop of
// them (no calls, no branches): libm's scalar expf would cost as much as the gate's matrix
// product at batch 64. Float: Cephes-style range reduction e^x = 2^n e^r, |r| <= ln2 / 2, with a
// degree-6 polynomial for e^r - 1, error about 1 ulp; tanh through expm1 so that it stays
// relatively accurate near 0. Double (used by the tests' double-precision gradient checks) goes
// to libm.

#include <bit>
#include <cmath>
#include <cstdint>

namespace fvl::fast {

// e^x = scale * (1 + pm1), computed without cancellation.
struct ExpParts {
  float scale, pm1;
};

[[gnu::always_inline]] inline ExpParts exp_parts(float x) {
  x = x < -87.0f ? -87.0f : x;
  x = x > 88.0f ? 88.0f : x;
  // n = round(x / ln2) by the 1.5 * 2^23 trick (exact for |x / ln2| < 2^22).
  const float shifter = 12582912.0f;
  const float n = (x * 1.44269504088896341f + shifter) - shifter;
  const float r = (x - n * 0.693359375f) - n * -2.12194440e-4f;  // Cody-Waite, ln2 = hi + lo
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  const float pm1 = p * r * r + r;  // e^r - 1
  const float scale = std::bit_cast<float>((static_cast<int32_t>(n) + 127) << 23);
  return {scale, pm1};
}

[[gnu::always_inline]] inline float exp(float x) {
  const auto e = exp_parts(x);
  return e.scale + e.scale * e.pm1;
}
[[gnu::always_inline]] inline float sigmoid(float x) { return 1.0f / (1.0f + fast::exp(-x)); }
[[gnu::always_inline]] inline float tanh(float x) {
  x = x < -9.0f ? -9.0f : x;  // |tanh| rounds to 1 beyond 9
  x = x > 9.0f ? 9.0f : x;
  const auto e = exp_parts(2.0f * x);
  const float em1 = (e.scale - 1.0f) + e.scale * e.pm1;  // expm1(2x)
  return em1 / (em1 + 2.0f);
}

inline double exp(double x) { return std::exp(x); }
inline double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }
inline double tanh(double x) { return std::tanh(x); }

}  // namespace fvl::fast

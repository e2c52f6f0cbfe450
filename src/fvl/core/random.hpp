#pragma once
// Seeded draws that give the same numbers with every standard library: std::mt19937_64's
// output is fixed by the standard, but std::uniform_int_distribution and std::shuffle are not, so
// a seed (a training run's shuffle, a validation split, a resumed checkpoint) would mean other
// data with another library. The simulator's own streams are sim/rng.hpp.

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <utility>

namespace fvl {

/// SplitMix64's finaliser: a good 64-bit mix, to derive the seeds of independent streams.
constexpr std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

/// Uniform in [0, 1), 53 random bits of one draw.
inline double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

/// Standard normal by Box-Muller from two uniform01() draws (one value per call: simple, and
/// independent of the order of the calls).
inline double standard_normal(std::mt19937_64& rng) {
  const double u1 = 1.0 - uniform01(rng);  // (0, 1]
  const double u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

/// An unbiased integer in [0, n), n >= 1 (rejection of the top partial range of 64-bit draws).
inline std::uint64_t uniform_below(std::mt19937_64& rng, std::uint64_t n) {
  const std::uint64_t limit = std::numeric_limits<std::uint64_t>::max() - std::numeric_limits<std::uint64_t>::max() % n;
  std::uint64_t x;
  do x = rng();
  while (x >= limit);
  return x % n;
}

/// Fisher-Yates over [first, last) of a random-access range, with uniform_below().
template <class It>
void portable_shuffle(It first, It last, std::mt19937_64& rng) {
  for (auto i = last - first; i > 1; --i)
    std::swap(first[i - 1], first[static_cast<decltype(i)>(uniform_below(rng, static_cast<std::uint64_t>(i)))]);
}

}  // namespace fvl

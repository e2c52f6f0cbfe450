#pragma once
// Seeded draws that give the same numbers with every standard library: std::mt19937_64's
// output is fixed by the standard, but std::uniform_int_distribution and std::shuffle are not, so
// a seed (a training run's shuffle, a validation split, a resumed checkpoint) would mean other
// data with another library. The simulator's own streams are sim/rng.hpp.

#include <cstdint>
#include <limits>
#include <random>
#include <utility>

namespace fvl {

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

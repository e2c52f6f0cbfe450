#pragma once
// The simulator's random numbers: seeded streams that give the same numbers on every platform and
// in every thread order. Each video draws from its own streams, derived from (seed, video index,
// purpose), so a video does not change when another is added, removed or run on another thread.
// The distributions are written out here (not std::normal_distribution, whose algorithm is
// library-defined), so a seed means the same data with any standard library.

#include <cmath>
#include <cstdint>
#include <random>

#include "fvl/core/random.hpp"

namespace fvl::sim {

using fvl::mix64;

/// What a stream is for; each purpose of each video has its own stream.
enum class Stream : std::uint64_t { Scenario = 1, Traffic = 2, Detections = 3, Appearance = 4, Camera = 5 };

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(mix64(seed)) {}
  /// The stream of `purpose` for video `video` of a set simulated with `seed`.
  static Rng stream(std::uint64_t seed, std::uint64_t video, Stream purpose) {
    return Rng(mix64(mix64(seed) ^ mix64(video * 0x100000001b3ull + static_cast<std::uint64_t>(purpose))));
  }

  /// Uniform in [0, 1), 53 random bits.
  double uniform() { return uniform01(engine_); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Uniform integer in [lo, hi].
  int integer(int lo, int hi) {
    return lo + static_cast<int>(uniform() * (hi - lo + 1)) % (hi - lo + 1);
  }
  bool bernoulli(double p) { return uniform() < p; }
  /// Standard normal by Box-Muller (one value per call: simple, and order-independent).
  double normal() { return standard_normal(engine_); }
  double normal(double mean, double sigma) { return mean + sigma * normal(); }
  double exponential(double mean) { return -mean * std::log(1.0 - uniform()); }
  /// Poisson by inversion of the CDF (means of a few at most here).
  int poisson(double mean) {
    if (mean <= 0) return 0;
    const double u = uniform();
    double p = std::exp(-mean), cdf = p;
    int k = 0;
    while (u > cdf && k < 1000) {
      ++k;
      p *= mean / k;
      cdf += p;
    }
    return k;
  }
  /// Index drawn with probabilities proportional to `weights` (n entries).
  template <class Container>
  int choose(const Container& weights) {
    double total = 0;
    for (double w : weights) total += w;
    double u = uniform() * total;
    int i = 0;
    for (double w : weights) {
      if (u < w) return i;
      u -= w;
      ++i;
    }
    return i - 1;
  }
  std::uint64_t bits() { return engine_(); }

 private:
  std::mt19937_64 engine_;
};

}  // namespace fvl::sim

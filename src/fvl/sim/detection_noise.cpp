#include "fvl/sim/detection_noise.hpp"

#include <algorithm>
#include <cmath>

#include "fvl/core/error.hpp"

namespace fvl::sim {

void DetectionNoise::validate(const std::string& where) const {
  if (!(jitter >= 0 && jitter <= 1)) throw InputError(where + ":det-jitter", "must be in [0, 1]");
  if (!(miss >= 0 && miss < 1)) throw InputError(where + ":det-miss", "must be in [0, 1)");
  if (!(false_positives >= 0 && false_positives <= 100))
    throw InputError(where + ":det-false-positives", "must be in [0, 100] per frame");
}

std::vector<Detection> detect(const std::vector<Observation>& truth, int frame, const PinholeCamera& camera,
                              const DetectionNoise& noise, Rng& rng) {
  std::vector<Detection> out;
  const double W = camera.width, H = camera.height;
  for (const Observation& o : truth) {
    if (!o.kept) continue;
    // Draw every random number whether or not the box is missed, so the settings change one
    // effect at a time (the same seed and another miss rate jitter the same boxes the same way).
    const bool missed = rng.uniform() < noise.miss;
    const double ex = rng.normal(), ey = rng.normal(), ew = rng.normal(), eh = rng.normal(), es = rng.normal();
    if (missed) continue;
    const Box& b = o.box;
    Box d{b.cx + noise.jitter * b.w * ex, b.cy + noise.jitter * b.h * ey, b.w * std::exp(noise.jitter * ew),
          b.h * std::exp(noise.jitter * eh)};
    d = d.clipped(W, H);
    if (d.w < 1 || d.h < 1) continue;
    Detection det;
    det.frame = frame;
    det.id = -1;
    det.box = d;
    det.score = std::clamp(0.55 + 0.4 * o.visible + 0.05 * es, 0.3, 1.0);
    out.push_back(det);
  }
  const int fp = rng.poisson(noise.false_positives);
  for (int k = 0; k < fp; ++k) {
    // A car-sized box standing on a random ground point 6-80 m ahead: its height is 1.5 fy / z.
    const double z = std::exp(rng.uniform(std::log(6.0), std::log(80.0)));
    const double h = 1.5 * camera.fy / z, w = h * rng.uniform(1.0, 2.4);
    const double bottom = camera.cy + 1.4 * camera.fy / z;
    const double cx = rng.uniform(0, W);
    const double score = rng.uniform(0.3, 0.65);
    const Box d = Box{cx, bottom - h / 2, w, h}.clipped(W, H);
    if (d.w < 4 || d.h < 4) continue;
    Detection det;
    det.frame = frame;
    det.id = -1;
    det.box = d;
    det.score = score;
    out.push_back(det);
  }
  return out;
}

}  // namespace fvl::sim

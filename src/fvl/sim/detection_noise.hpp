#pragma once
// A detector's errors on the true boxes, for the MOT-format detections of a simulated video:
//   - a true box is missed with probability `miss`;
//   - a detected box is jittered: centre by N(0, (jitter w)^2) and N(0, (jitter h)^2), width and
//     height by a factor exp(N(0, jitter^2)); then clipped to the image;
//   - false positives: a Poisson(`false_positives`) number per frame, car-sized boxes at random
//     ground points ahead, with low scores;
//   - scores: true detections ~ 0.55 + 0.4 visibility + N(0, 0.05), clamped to [0.3, 1];
//     false positives ~ U(0.3, 0.65).
// Defaults are those of a COCO Mask R-CNN on 1280x640 street video as the paper used it.

#include <vector>

#include "fvl/data/detections.hpp"
#include "fvl/geometry/camera.hpp"
#include "fvl/sim/rng.hpp"
#include "fvl/sim/visibility.hpp"

namespace fvl::sim {

struct DetectionNoise {
  double jitter = 0.04;          ///< relative box noise (fraction of the box size)
  double miss = 0.08;            ///< probability that a true box is not detected
  double false_positives = 0.15; ///< mean false positives per frame
  /// Throws InputError naming `where` for values out of range (negative, miss >= 1, jitter > 1).
  void validate(const std::string& where) const;
};

/// The detections of one frame from its kept observations (MOT: id -1, class -1, visibility -1).
std::vector<Detection> detect(const std::vector<Observation>& truth, int frame, const PinholeCamera& camera,
                              const DetectionNoise& noise, Rng& rng);

}  // namespace fvl::sim

#pragma once
// What a detector and tracker would report of each vehicle in a frame: its image box and how much
// of it is visible. The box is the vehicle's full (amodal) extent, the bounding box of its
// projected 3-D boxes, clipped to the image; the visible fraction is the share of its silhouette
// that is both inside the image and not hidden by nearer vehicles or scenery, measured by casting
// rays on a grid over the amodal box.

#include <vector>

#include "fvl/geometry/box.hpp"
#include "fvl/sim/scene.hpp"

namespace fvl::sim {

struct VisibilitySpec {
  double min_width = 10;       ///< pixels, of the clipped box; narrower boxes are dropped
  double min_height = 16;      ///< pixels; the smallest cars a COCO detector finds at 1280x640
  double min_visible = 0.3;    ///< dropped when less of the vehicle than this is visible
  int grid = 20;               ///< rays per side of the visibility grid
};

struct Observation {
  int id = 0;
  Box full;               ///< amodal box, unclipped
  Box box;                ///< clipped to the image: the ground-truth box
  double visible = 0;     ///< visible fraction, 0..1
  double distance = 0;    ///< metres from the camera to the vehicle centre
  bool kept = false;      ///< passes the size and visibility thresholds
};

/// Observations of every vehicle of `scene` (except the camera car) in front of the camera whose
/// box overlaps the image, kept or not, in id order.
std::vector<Observation> observe(const Scene& scene, const VisibilitySpec& spec);

/// The visible fraction of one vehicle (see the header comment).
double visible_fraction(const Scene& scene, int object, const Box& full, int grid);

}  // namespace fvl::sim

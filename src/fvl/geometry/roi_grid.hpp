#pragma once
// Where the motion-appearance feature O_t samples the flow (Method, "Motion-Appearance
// Encoding"): the box expanded about its centre by a context factor, cut into a 5x5 grid of
// cells, each cell the mean of samples x samples bilinear samples at regular positions inside it
// (RoIAlign's sampling). The perception stage samples a dense flow map at these points; the
// simulator evaluates its true motion field at the very same points, so features computed
// either way mean the same thing.

#include <array>
#include <vector>

#include "fvl/geometry/box.hpp"

namespace fvl {

struct RoiGridSpec {
  /// Expansion of the box, so the ROI also sees the background around the vehicle and O_t encodes
  /// its motion relative to the scene. 1.2 is the value of the authors' released feature code.
  double context = 1.2;
  int cells = 5;    ///< cells per side: 5 gives O_t in R^50
  int samples = 2;  ///< samples per cell side (2 x 2 = 4 samples per cell)
};

/// The sample points (x, y), cell-major: cell (row r, column c) owns points
/// [(r * cells + c) * samples^2, ... + samples^2). Points are in pixel-index coordinates, where
/// pixel (i, j)'s centre is (i, j) (box coordinates minus 0.5), as cv::remap and array
/// interpolation use them; clamped into [0, width-1] x [0, height-1], so a box partly outside the
/// image repeats its border values.
std::vector<std::array<double, 2>> roi_sample_points(const Box& box, const RoiGridSpec& spec, int width,
                                                     int height);

}  // namespace fvl

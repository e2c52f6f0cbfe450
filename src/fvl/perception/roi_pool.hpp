#pragma once
// The motion-appearance feature O_t (Method, "Motion-Appearance Encoding"): the motion field
// ROI-pooled over the box expanded by the context factor, with bilinear interpolation, to a 5x5
// grid of cells of (u, v). The sample points are geometry/roi_grid.hpp's (shared with the
// simulator's true features); each cell is the mean of its bilinear samples.

#include <vector>

#include <opencv2/core.hpp>

#include "fvl/data/track.hpp"
#include "fvl/geometry/roi_grid.hpp"

namespace fvl::perception {

/// Pools a CV_32FC2 motion map over `box` (pixels of the map's frame): cells row-major, top row
/// first, each (u, v), 2 * cells^2 values. A box partly or wholly outside the image samples the
/// border (points are clamped). Samples that are unknown (non-finite or above 1e9, Middlebury's
/// marker) are left out of their cell's mean; a cell with none is 0.
std::vector<float> roi_pool(const cv::Mat& motion, const Box& box, const RoiGridSpec& spec = {});

/// O_t in R^50 (spec.cells must be 5).
FlowFeature roi_pool_feature(const cv::Mat& motion, const Box& box, const RoiGridSpec& spec = {});

/// Bilinear value of a CV_32FC2 map at (x, y) in pixel-index coordinates (pixel centres at
/// integers), x in [0, cols-1], y in [0, rows-1].
cv::Vec2f bilinear(const cv::Mat& map, double x, double y);

}  // namespace fvl::perception

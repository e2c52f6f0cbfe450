#pragma once
// The true motion field between two frames, from the scene geometry: static surfaces (road,
// buildings) move only through the camera's motion; a vehicle's points move rigidly with the
// vehicle; the sky moves with the camera's rotation only.
//
// The flow feature O_t of a track is the true map of frame t as data/track.hpp defines it: the
// motion from frame t-1 to frame t on frame t's grid (for a pixel p of frame t, p - q with q
// where frame t-1 showed the same surface point), sampled exactly at
// fvl::roi_sample_points(X_t, RoiGridSpec{}, W, H) (pixel-index coordinates: the field is
// evaluated at the continuous point index + 0.5, geometry/roi_grid.hpp) and averaged per cell;
// (u, v) pixels per frame. It is what a perfect flow method gives for
// perception::FlowEstimator::causal_flow(frame t-1, frame t). The first frame of a video reuses
// the map of the second (the pair 1 -> 2 on frame 2), sampled at its own box, as perception does.

#include <array>
#include <filesystem>
#include <optional>

#include <opencv2/core.hpp>

#include "fvl/data/track.hpp"
#include "fvl/sim/scene.hpp"

namespace fvl::sim {

/// Motion (du, dv) of the surface seen at continuous pixel (u, v) of `from` into the image of `to`
/// (either may be the earlier frame); nullopt when the point is not in front of `to`'s camera.
std::optional<std::array<double, 2>> true_motion(const Scene& from, const Scene& to, double u, double v);

/// O_t of a box: `previous`/`current` the scenes of frames t-1 and t, `box` X_t (see the header
/// comment; for the first frame, the scenes of frames 1 and 2 with the first frame's box). A
/// sample whose point was behind the previous camera is skipped; a cell with no valid sample is 0.
FlowFeature flow_feature(const Scene& previous, const Scene& current, const Box& box);

/// The true map of `current` (the motion from `previous` to `current` on current's grid) for the
/// whole frame, CV_32FC2 (u, v); NaN where unknown.
cv::Mat dense_motion(const Scene& previous, const Scene& current);

/// dense_motion() is written as motion/<frame>.flo by data/flo.hpp's write_flo (NaN as 1e10).

}  // namespace fvl::sim

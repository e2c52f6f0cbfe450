#pragma once
// The true motion field between two frames: for a pixel of frame t, where the surface point it
// shows is in frame t+1. Static surfaces (road, buildings) move only through the camera's motion;
// a vehicle's points move rigidly with the vehicle; the sky moves with the camera's rotation only.
// This is the forward optical flow of frame t that a perfect flow method would compute from the
// pair (t, t+1).
//
// The flow feature O_t of a track (data/track.hpp) is this field sampled exactly at
// fvl::roi_sample_points(X_t, RoiGridSpec{}, W, H) (pixel-index coordinates: the field is
// evaluated at the continuous point index + 0.5, geometry/roi_grid.hpp) and averaged per cell:
// (u, v) pixels per frame, the motion from frame t to frame t+1, on frame t. Convention for the last frame N of a video,
// which has no frame N+1: O_N is the field of the last pair (N-1 -> N), defined on frame N-1,
// sampled at the points of X_N, which is what a perception stage that computed the flow of the
// pair (N-1, N) on frame N-1 and reused it would give.

#include <array>
#include <filesystem>
#include <optional>

#include <opencv2/core.hpp>

#include "fvl/data/track.hpp"
#include "fvl/sim/scene.hpp"

namespace fvl::sim {

/// Motion (du, dv) of the surface seen at continuous pixel (u, v) of `from` into the image of `to`;
/// nullopt when the point leaves the front of the camera.
std::optional<std::array<double, 2>> true_motion(const Scene& from, const Scene& to, double u, double v);

/// O_t of a box: `from`/`to` the scenes of frames t and t+1, `box` X_t (see the header comment).
/// A sample whose point leaves the camera's front is skipped; a cell with no valid sample is 0.
FlowFeature flow_feature(const Scene& from, const Scene& to, const Box& box);

/// The dense field of a whole frame, CV_32FC2 (u, v); NaN where unknown.
cv::Mat dense_motion(const Scene& from, const Scene& to);

/// Middlebury .flo: "PIEH", width, height (int32), then (u, v) float32 per pixel, row-major;
/// unknown values as 1e10 (Middlebury's convention). Written atomically.
void write_flo(const std::filesystem::path& path, const cv::Mat& flow);
/// Reads a .flo file (CV_32FC2); errors name the file.
cv::Mat read_flo(const std::filesystem::path& path);

}  // namespace fvl::sim

#pragma once
// Rendering a frame of the scene into an image: a ray per pixel through the pinhole, the nearest
// surface by depth (sim/scene.hpp), then procedural textures dense enough for optical flow:
// asphalt grain, lane and stop lines, crosswalks, concrete sidewalks, building facades with
// windows, vehicles with paint grain, glass, lamps and wheels, and a cloudy sky. Textures are
// fixed to the surfaces (world or vehicle coordinates), so they move exactly as the true motion
// field says, and are filtered by the pixel footprint (mip levels), so distant ground does not
// shimmer.

#include <opencv2/core.hpp>

#include "fvl/sim/scene.hpp"
#include "fvl/sim/world.hpp"

namespace fvl::sim {

/// Renders `scene` of `world` into `bgr` (CV_8UC3, the camera's size; reallocated if needed).
void render(const World& world, const Scene& scene, cv::Mat& bgr);

/// The ground's colour at a world point, `footprint` metres per pixel (for filtering). Exposed for
/// tests: markings where the world has them, asphalt elsewhere on the road.
std::array<float, 3> ground_color(const World& world, double x, double y, double footprint);

}  // namespace fvl::sim

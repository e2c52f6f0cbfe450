#pragma once
// Pinhole camera in OpenCV's convention: camera frame x right, y down, z forward (optical axis);
// pixel (u, v) = (fx x / z + cx, fy y / z + cy), continuous coordinates, (0, 0) the top-left
// corner of the top-left pixel.

#include <array>
#include <optional>
#include <string>

namespace fvl {

struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;

  /// Square pixels, principal point at the image centre, horizontal field of view in degrees.
  static PinholeCamera from_fov(int width, int height, double horizontal_fov_deg);

  /// Pixel of a camera-frame point; nullopt behind the camera (z <= near).
  std::optional<std::array<double, 2>> project(double x, double y, double z, double near = 1e-3) const {
    if (z <= near) return std::nullopt;
    return std::array<double, 2>{fx * x / z + cx, fy * y / z + cy};
  }
  /// Horizontal field of view, degrees.
  double horizontal_fov_deg() const;
};

}  // namespace fvl

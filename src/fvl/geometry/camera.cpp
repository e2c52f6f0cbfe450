#include "fvl/geometry/camera.hpp"

#include <cmath>
#include <numbers>

namespace fvl {

PinholeCamera PinholeCamera::from_fov(int width, int height, double horizontal_fov_deg) {
  PinholeCamera c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = 0.5 * width / std::tan(0.5 * horizontal_fov_deg * std::numbers::pi / 180.0);
  c.cx = 0.5 * width;
  c.cy = 0.5 * height;
  return c;
}

double PinholeCamera::horizontal_fov_deg() const {
  return 2.0 * std::atan(0.5 * width / fx) * 180.0 / std::numbers::pi;
}

}  // namespace fvl

#include "fvl/geometry/roi_grid.hpp"

#include <algorithm>

namespace fvl {

std::vector<std::array<double, 2>> roi_sample_points(const Box& box, const RoiGridSpec& spec, int width,
                                                     int height) {
  const Box roi = box.scaled(spec.context);
  const int n = spec.cells, s = spec.samples;
  const double cell_w = roi.w / n, cell_h = roi.h / n;
  std::vector<std::array<double, 2>> points;
  points.reserve(static_cast<std::size_t>(n * n * s * s));
  // Pixel centres sit at integer + 0.5 in continuous coordinates; sampling a map stored per pixel
  // at continuous point p means interpolating at p - 0.5.
  const double max_x = std::max(0, width - 1), max_y = std::max(0, height - 1);
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c)
      for (int sy = 0; sy < s; ++sy)
        for (int sx = 0; sx < s; ++sx) {
          const double x = roi.x1() + (c + (sx + 0.5) / s) * cell_w - 0.5;
          const double y = roi.y1() + (r + (sy + 0.5) / s) * cell_h - 0.5;
          points.push_back({std::clamp(x, 0.0, max_x), std::clamp(y, 0.0, max_y)});
        }
  return points;
}

}  // namespace fvl

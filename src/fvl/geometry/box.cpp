#include "fvl/geometry/box.hpp"

#include <algorithm>

namespace fvl {

Box Box::clipped(double width, double height) const {
  const double a = std::clamp(x1(), 0.0, width), b = std::clamp(y1(), 0.0, height);
  const double c = std::clamp(x2(), 0.0, width), d = std::clamp(y2(), 0.0, height);
  return Box::from_corners(a, b, std::max(a, c), std::max(b, d));
}

double iou(const Box& a, const Box& b) {
  const double area_a = a.area(), area_b = b.area();
  if (area_a <= 0 || area_b <= 0) return 0.0;
  const double iw = std::min(a.x2(), b.x2()) - std::max(a.x1(), b.x1());
  const double ih = std::min(a.y2(), b.y2()) - std::max(a.y1(), b.y1());
  if (iw <= 0 || ih <= 0) return 0.0;
  const double inter = iw * ih;
  return inter / (area_a + area_b - inter);
}

}  // namespace fvl

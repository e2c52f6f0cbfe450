#pragma once
// Bounding boxes in the paper's notation: X_t = [c^x_t, c^y_t, w_t, h_t], pixels.
// Pixel coordinates are continuous: x1 = cx - w/2, x2 = cx + w/2, so w = x2 - x1.

#include <array>
#include <cmath>

namespace fvl {

struct Box {
  double cx = 0, cy = 0, w = 0, h = 0;

  static Box from_corners(double x1, double y1, double x2, double y2) {
    return {(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1};
  }
  /// {x1, y1, x2, y2}.
  std::array<double, 4> corners() const { return {cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2}; }
  double x1() const { return cx - w / 2; }
  double y1() const { return cy - h / 2; }
  double x2() const { return cx + w / 2; }
  double y2() const { return cy + h / 2; }
  double area() const { return (w > 0 && h > 0) ? w * h : 0.0; }
  bool finite() const { return std::isfinite(cx) && std::isfinite(cy) && std::isfinite(w) && std::isfinite(h); }
  /// The part of the box inside the image [0, width] x [0, height] (zero size when outside).
  Box clipped(double width, double height) const;
  /// The box scaled about its centre by `factor` (the ROI context expansion, for instance).
  Box scaled(double factor) const { return {cx, cy, w * factor, h * factor}; }
  friend bool operator==(const Box&, const Box&) = default;
};

/// Writes cx, cy, w, h at `d` as floats, the order of every box tensor; returns d + 4.
inline float* put_floats(const Box& b, float* d) {
  d[0] = static_cast<float>(b.cx), d[1] = static_cast<float>(b.cy), d[2] = static_cast<float>(b.w),
  d[3] = static_cast<float>(b.h);
  return d + 4;
}

/// Intersection over union; 0 when the boxes are disjoint or either has zero area.
double iou(const Box& a, const Box& b);

/// Euclidean distance between box centres, in pixels: the displacement of FDE and ADE.
inline double center_distance(const Box& a, const Box& b) {
  return std::hypot(a.cx - b.cx, a.cy - b.cy);
}

}  // namespace fvl

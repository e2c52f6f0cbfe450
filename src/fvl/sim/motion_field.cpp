#include "fvl/sim/motion_field.hpp"

#include <cmath>
#include <limits>

#include "fvl/core/error.hpp"
#include "fvl/geometry/roi_grid.hpp"

namespace fvl::sim {

std::optional<std::array<double, 2>> true_motion(const Scene& from, const Scene& to, double u, double v) {
  const Hit hit = from.cast(u, v);
  const PinholeCamera& K = to.intrinsics;
  Vec3 pc;
  if (hit.kind == Hit::Sky) {
    // A point at infinity: only the rotation moves it.
    const auto& R = to.camera.R;
    const Vec3 d = hit.point;
    pc = {R[0] * d.x + R[1] * d.y + R[2] * d.z, R[3] * d.x + R[4] * d.y + R[5] * d.z,
          R[6] * d.x + R[7] * d.y + R[8] * d.z};
  } else {
    Vec3 p = hit.point;
    if (hit.kind == Hit::Box) {
      const int object = from.boxes[static_cast<std::size_t>(hit.box)].object;
      const auto a = from.objects.find(object);
      const auto b = to.objects.find(object);
      if (object >= 0 && a != from.objects.end() && b != to.objects.end()) {
        // Rigid motion of the vehicle: into its frame at t, out of its frame at t+1.
        const double ca = std::cos(a->second.theta), sa = std::sin(a->second.theta);
        const double dx = p.x - a->second.center.x, dy = p.y - a->second.center.y;
        const double lx = dx * ca + dy * sa, ly = -dx * sa + dy * ca;
        const double cb = std::cos(b->second.theta), sb = std::sin(b->second.theta);
        p.x = b->second.center.x + lx * cb - ly * sb;
        p.y = b->second.center.y + lx * sb + ly * cb;
      }
    }
    pc = to.camera.to_camera(p);
  }
  if (pc.z <= 1e-3) return std::nullopt;
  const double u1 = K.fx * pc.x / pc.z + K.cx, v1 = K.fy * pc.y / pc.z + K.cy;
  return std::array<double, 2>{u1 - u, v1 - v};
}

namespace {
// The true map of `current` at continuous pixel (u, v): p - q, q where `previous` showed the point
// (data/track.hpp); nullopt where the point was behind the previous camera.
std::optional<std::array<double, 2>> causal_motion(const Scene& previous, const Scene& current, double u, double v) {
  const auto back = true_motion(current, previous, u, v);
  if (!back) return std::nullopt;
  return std::array<double, 2>{-(*back)[0], -(*back)[1]};
}
}  // namespace

FlowFeature flow_feature(const Scene& previous, const Scene& current, const Box& box) {
  const RoiGridSpec spec{};
  const auto points = roi_sample_points(box, spec, current.intrinsics.width, current.intrinsics.height);
  const int per_cell = spec.samples * spec.samples;
  FlowFeature f{};
  for (int cell = 0; cell < spec.cells * spec.cells; ++cell) {
    double su = 0, sv = 0;
    int n = 0;
    for (int k = 0; k < per_cell; ++k) {
      const auto& p = points[static_cast<std::size_t>(cell * per_cell + k)];
      // Pixel-index coordinates -> continuous pixel coordinates.
      const auto m = causal_motion(previous, current, p[0] + 0.5, p[1] + 0.5);
      if (!m) continue;
      su += (*m)[0];
      sv += (*m)[1];
      ++n;
    }
    if (n > 0) {
      f[static_cast<std::size_t>(2 * cell)] = static_cast<float>(su / n);
      f[static_cast<std::size_t>(2 * cell + 1)] = static_cast<float>(sv / n);
    }
  }
  return f;
}

cv::Mat dense_motion(const Scene& previous, const Scene& current) {
  const int W = current.intrinsics.width, H = current.intrinsics.height;
  cv::Mat flow(H, W, CV_32FC2);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < H; ++y) {
    auto* row = flow.ptr<cv::Vec2f>(y);
    for (int x = 0; x < W; ++x) {
      const auto m = causal_motion(previous, current, x + 0.5, y + 0.5);
      row[x] = m ? cv::Vec2f(static_cast<float>((*m)[0]), static_cast<float>((*m)[1])) : cv::Vec2f(nan, nan);
    }
  }
  return flow;
}

}  // namespace fvl::sim

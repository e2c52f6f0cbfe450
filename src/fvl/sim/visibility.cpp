#include "fvl/sim/visibility.hpp"

#include <algorithm>
#include <cmath>

namespace fvl::sim {

double visible_fraction(const Scene& scene, int object, const Box& full, int grid) {
  const double W = scene.intrinsics.width, H = scene.intrinsics.height;
  int silhouette = 0, visible = 0;
  for (int j = 0; j < grid; ++j)
    for (int i = 0; i < grid; ++i) {
      const double u = full.x1() + (i + 0.5) / grid * full.w, v = full.y1() + (j + 0.5) / grid * full.h;
      if (!scene.cast_object(u, v, object)) continue;
      ++silhouette;
      if (u < 0 || v < 0 || u >= W || v >= H) continue;
      const Hit h = scene.cast(u, v);
      if (h.kind == Hit::Box && scene.boxes[static_cast<std::size_t>(h.box)].object == object) ++visible;
    }
  return silhouette > 0 ? static_cast<double>(visible) / silhouette : 0.0;
}

std::vector<Observation> observe(const Scene& scene, const VisibilitySpec& spec) {
  std::vector<int> ids;
  for (const auto& [id, parts] : scene.parts) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  const double W = scene.intrinsics.width, H = scene.intrinsics.height;
  std::vector<Observation> out;
  for (int id : ids) {
    const auto full = scene.project_object(id);
    if (!full) continue;
    const Box clipped = full->clipped(W, H);
    if (clipped.w <= 0 || clipped.h <= 0) continue;
    Observation o;
    o.id = id;
    o.full = *full;
    o.box = clipped;
    const ObjectPose& pose = scene.objects.at(id);
    o.distance = std::hypot(pose.center.x - scene.camera.position.x, pose.center.y - scene.camera.position.y);
    // Only boxes that pass the cheap size test pay for the visibility rays.
    if (clipped.w >= spec.min_width && clipped.h >= spec.min_height) {
      o.visible = visible_fraction(scene, id, *full, spec.grid);
      o.kept = o.visible >= spec.min_visible;
    }
    out.push_back(o);
  }
  return out;
}

}  // namespace fvl::sim

#include "fvl/sim/scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace fvl::sim {
namespace {
constexpr double kNear = 0.3;      // metres: boxes are clipped to this near plane when projected
constexpr double kFarCull = 450;   // metres: scenery beyond is not in the scene
}  // namespace

bool intersect(const SceneBox& b, Vec3 origin, Vec3 dir, double& t, int& face, Vec3& local) {
  const double c = b.cos_theta, s = b.sin_theta;
  const Vec3 d{origin.x - b.center.x, origin.y - b.center.y, origin.z - b.center.z};
  const double o[3] = {d.x * c + d.y * s, -d.x * s + d.y * c, d.z};
  const double r[3] = {dir.x * c + dir.y * s, -dir.x * s + dir.y * c, dir.z};
  const double h[3] = {b.hx, b.hy, b.hz};
  double t_near = -std::numeric_limits<double>::infinity(), t_far = std::numeric_limits<double>::infinity();
  int near_face = 0;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(r[i]) < 1e-12) {
      if (std::abs(o[i]) > h[i]) return false;
      continue;
    }
    double t1 = (-h[i] - o[i]) / r[i], t2 = (h[i] - o[i]) / r[i];
    // Entering through the +h face when moving in -i, through the -h face when moving in +i.
    int f = r[i] < 0 ? 2 * i : 2 * i + 1;
    if (t1 > t2) std::swap(t1, t2);
    if (t1 > t_near) t_near = t1, near_face = f;
    t_far = std::min(t_far, t2);
    if (t_near > t_far) return false;
  }
  if (t_near <= 1e-6 || t_far < t_near) return false;
  t = t_near;
  face = near_face;
  local = {o[0] + r[0] * t, o[1] + r[1] * t, o[2] + r[2] * t};
  return true;
}

void vehicle_boxes(const VehicleSnapshot& v, std::vector<SceneBox>& out) {
  const VehicleBody& b = v.body;
  const Vec2 f = Vec2::heading(v.theta);
  auto part = [&](double offset, double length, double width, double z0, double z1, Material m, bool cab) {
    SceneBox s;
    const Vec2 c = v.center + f * offset;
    s.center = {c.x, c.y, 0.5 * (z0 + z1)};
    s.theta = v.theta;
    s.hx = length / 2;
    s.hy = width / 2;
    s.hz = (z1 - z0) / 2;
    s.object = v.id;
    s.material = m;
    s.color = b.color;
    s.style = b.style;
    s.front_is_cab = cab;
    s.finish();
    out.push_back(s);
  };
  const double clearance = 0.15;
  switch (b.kind) {
    case VehicleKind::Car: {
      const double belt = clearance + 0.55 * (b.height - clearance);
      part(0, b.length, b.width, clearance, belt, Material::Body, false);
      part(-0.06 * b.length, 0.52 * b.length, 0.88 * b.width, belt, b.height, Material::Cabin, false);
      break;
    }
    case VehicleKind::Van: {
      const double belt = clearance + 0.45 * (b.height - clearance);
      part(0, b.length, b.width, clearance, belt, Material::Body, false);
      part(-0.07 * b.length, 0.80 * b.length, 0.94 * b.width, belt, b.height, Material::Cabin, false);
      break;
    }
    case VehicleKind::Truck: {
      const double cab = 2.2, cargo = b.length - cab - 0.2;
      part(b.length / 2 - cab / 2, cab, b.width - 0.06, 0.35, b.height - 0.35, Material::Cabin, true);
      part(-b.length / 2 + cargo / 2, cargo, b.width, 1.0, b.height, Material::Cargo, false);
      part(-b.length / 2 + cargo / 2, cargo, b.width - 0.5, 0.35, 1.0, Material::Metal, false);
      out.back().color = {0.12f, 0.12f, 0.13f};
      break;
    }
  }
}

Vec3 Scene::ray(double u, double v) const {
  const Vec3 d{(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, 1.0};
  const double n = std::sqrt(d.dot(d));
  return camera.to_world_dir(d * (1.0 / n));
}

std::optional<Box> Scene::project(const SceneBox& b) const {
  const double c = b.cos_theta, s = b.sin_theta;
  Vec3 corners[8];
  for (int i = 0; i < 8; ++i) {
    const double lx = (i & 1) ? b.hx : -b.hx, ly = (i & 2) ? b.hy : -b.hy, lz = (i & 4) ? b.hz : -b.hz;
    const Vec3 w{b.center.x + lx * c - ly * s, b.center.y + lx * s + ly * c, b.center.z + lz};
    corners[i] = camera.to_camera(w);
  }
  static constexpr int edges[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                       {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  bool any = false;
  auto add = [&](const Vec3& p) {
    const double u = intrinsics.fx * p.x / p.z + intrinsics.cx, v = intrinsics.fy * p.y / p.z + intrinsics.cy;
    x0 = std::min(x0, u), x1 = std::max(x1, u), y0 = std::min(y0, v), y1 = std::max(y1, v);
    any = true;
  };
  for (const auto& e : edges) {
    Vec3 a = corners[e[0]], q = corners[e[1]];
    if (a.z < kNear && q.z < kNear) continue;
    if (a.z < kNear) a = a + (q - a) * ((kNear - a.z) / (q.z - a.z));
    if (q.z < kNear) q = q + (a - q) * ((kNear - q.z) / (a.z - q.z));
    add(a);
    add(q);
  }
  if (!any) return std::nullopt;
  return Box::from_corners(x0, y0, x1, y1);
}

std::optional<Box> Scene::project_object(int object) const {
  const auto it = parts.find(object);
  if (it == parts.end()) return std::nullopt;
  std::optional<Box> out;
  for (int i : it->second) {
    const auto b = project(boxes[static_cast<std::size_t>(i)]);
    if (!b) continue;
    if (!out) {
      out = b;
    } else {
      out = Box::from_corners(std::min(out->x1(), b->x1()), std::min(out->y1(), b->y1()),
                              std::max(out->x2(), b->x2()), std::max(out->y2(), b->y2()));
    }
  }
  return out;
}

Scene Scene::build(const World& world, const std::vector<VehicleSnapshot>& snapshot, int ego_id,
                   const CameraPose& camera, const PinholeCamera& intrinsics, double time) {
  Scene sc;
  sc.time = time;
  sc.camera = camera;
  sc.intrinsics = intrinsics;
  const Vec2 cam{camera.position.x, camera.position.y};
  const Vec2 fwd = Vec2::heading(camera.theta);
  for (const StaticBox& s : world.scenery) {
    const Vec2 d = s.center - cam;
    const double reach = std::max(s.half_length, s.half_width);
    if (d.norm() - reach > kFarCull) continue;
    if (d.dot(fwd) < -reach) continue;  // wholly behind the camera
    SceneBox b;
    b.center = {s.center.x, s.center.y, 0.5 * (s.z0 + s.z1)};
    b.theta = s.theta;
    b.hx = s.half_length;
    b.hy = s.half_width;
    b.hz = 0.5 * (s.z1 - s.z0);
    b.material = static_cast<Material>(s.material);
    b.color = s.color;
    b.style = static_cast<int>(std::lround(s.center.x * 7 + s.center.y * 13)) & 0xffff;
    b.signal_arm = s.signal_arm;
    b.finish();
    sc.boxes.push_back(b);
  }
  for (const VehicleSnapshot& v : snapshot) {
    sc.objects[v.id] = {v.center, v.theta};
    if (v.id == ego_id) continue;
    const std::size_t first = sc.boxes.size();
    vehicle_boxes(v, sc.boxes);
    auto& list = sc.parts[v.id];
    for (std::size_t i = first; i < sc.boxes.size(); ++i) list.push_back(static_cast<int>(i));
  }
  sc.rects.resize(sc.boxes.size());
  for (std::size_t i = 0; i < sc.boxes.size(); ++i) {
    const auto b = sc.project(sc.boxes[i]);
    if (!b) continue;
    ScreenRect r;
    r.x0 = std::max(0, static_cast<int>(std::floor(b->x1())) - 1);
    r.y0 = std::max(0, static_cast<int>(std::floor(b->y1())) - 1);
    r.x1 = std::min(intrinsics.width, static_cast<int>(std::ceil(std::min(b->x2(), 1e6))) + 1);
    r.y1 = std::min(intrinsics.height, static_cast<int>(std::ceil(std::min(b->y2(), 1e6))) + 1);
    sc.rects[i] = r;
  }
  return sc;
}

Hit Scene::cast(double u, double v) const {
  const Vec3 dir = ray(u, v);
  Hit hit;
  hit.kind = Hit::Sky;
  hit.t = std::numeric_limits<double>::infinity();
  hit.point = dir;
  if (dir.z < -1e-9) {
    hit.kind = Hit::Ground;
    hit.t = -camera.position.z / dir.z;
    hit.point = camera.position + dir * hit.t;
  }
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    if (!rects[i].contains(u, v)) continue;
    double t;
    int face;
    Vec3 local;
    if (intersect(boxes[i], camera.position, dir, t, face, local) && t < hit.t) {
      hit.kind = Hit::Box;
      hit.t = t;
      hit.box = static_cast<int>(i);
      hit.face = face;
      hit.local = local;
      hit.point = camera.position + dir * t;
    }
  }
  return hit;
}

std::optional<Hit> Scene::cast_object(double u, double v, int object) const {
  const auto it = parts.find(object);
  if (it == parts.end()) return std::nullopt;
  const Vec3 dir = ray(u, v);
  std::optional<Hit> best;
  for (int i : it->second) {
    double t;
    int face;
    Vec3 local;
    if (intersect(boxes[static_cast<std::size_t>(i)], camera.position, dir, t, face, local) &&
        (!best || t < best->t)) {
      Hit h;
      h.kind = Hit::Box;
      h.t = t;
      h.box = i;
      h.face = face;
      h.local = local;
      h.point = camera.position + dir * t;
      best = h;
    }
  }
  return best;
}

}  // namespace fvl::sim

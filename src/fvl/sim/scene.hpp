#pragma once
// The 3-D scene of one frame as the camera sees it: oriented boxes (vehicle parts, buildings,
// poles, signal heads) over a flat ground plane under the sky, and ray casting against it. The
// renderer, the visibility of each vehicle and the true motion field all cast rays through this
// one function, so what is drawn, what counts as visible and the flow all agree.

#include <array>
#include <cmath>
#include <optional>
#include <unordered_map>
#include <vector>

#include "fvl/geometry/box.hpp"
#include "fvl/sim/camera_rig.hpp"
#include "fvl/sim/traffic.hpp"
#include "fvl/sim/world.hpp"

namespace fvl::sim {

enum class Material : int { Facade = 0, Metal, Signal, Sign, Body, Cabin, Cargo };

/// A box: centre, heading, half extents along its forward (x), left (y) and up (z) axes.
struct SceneBox {
  Vec3 center;
  double theta = 0;
  double hx = 1, hy = 1, hz = 1;
  int object = -1;  ///< vehicle id; -1 for scenery
  Material material = Material::Facade;
  std::array<float, 3> color{0.5f, 0.5f, 0.5f};
  int style = 0;       ///< texture variant
  int signal_arm = -1;
  bool front_is_cab = false;  ///< truck cab: its front face carries the lamps
  double cos_theta = 1, sin_theta = 0;  ///< of theta; set by finish()
  /// Caches the heading's cosine and sine (ray casting runs per pixel).
  void finish() {
    cos_theta = std::cos(theta);
    sin_theta = std::sin(theta);
  }
};

/// Where a ray from the camera meets the scene.
struct Hit {
  enum Kind { Sky, Ground, Box } kind = Sky;
  double t = 0;      ///< distance along the (unit) ray
  Vec3 point;        ///< world point (Sky: the ray direction)
  int box = -1;      ///< index into Scene::boxes (Box)
  int face = 0;      ///< 0 +x front, 1 -x back, 2 +y left, 3 -y right, 4 +z top, 5 -z bottom
  Vec3 local;        ///< hit point in the box frame (Box)
};

/// A vehicle's ground pose, to move its surface points between frames.
struct ObjectPose {
  Vec2 center;
  double theta = 0;
};

/// Pixel rectangle [x0, x1) x [y0, y1) that a box can cover (clipped to a margin around the image).
struct ScreenRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x1 <= x0 || y1 <= y0; }
  bool contains(double u, double v) const { return u >= x0 && u < x1 && v >= y0 && v < y1; }
};

struct Scene {
  double time = 0;
  CameraPose camera;
  PinholeCamera intrinsics;
  std::vector<SceneBox> boxes;
  std::vector<ScreenRect> rects;                   ///< per box
  std::unordered_map<int, ObjectPose> objects;     ///< per vehicle id
  std::unordered_map<int, std::vector<int>> parts; ///< per vehicle id: its box indices

  /// Builds the frame's scene: the scenery of `world`, the vehicles of `snapshot` (the camera
  /// car `ego_id` is not drawn: it is behind the camera) and the screen rectangles.
  static Scene build(const World& world, const std::vector<VehicleSnapshot>& snapshot, int ego_id,
                     const CameraPose& camera, const PinholeCamera& intrinsics, double time);

  /// Unit world direction of the ray through continuous pixel coordinates (u, v).
  Vec3 ray(double u, double v) const;
  /// Nearest surface along the ray through (u, v).
  Hit cast(double u, double v) const;
  /// Like cast, restricted to the boxes of vehicle `object` (nullopt when the ray misses it).
  std::optional<Hit> cast_object(double u, double v, int object) const;
  /// The image box of one scene box (bounding box of its projected edges, clipped to the near
  /// plane), unclipped by the image; nullopt when all of it is behind the camera.
  std::optional<Box> project(const SceneBox& b) const;
  /// The image box of a vehicle (all its parts), unclipped by the image.
  std::optional<Box> project_object(int object) const;
};

/// Intersects a ray with a box: true with the entry distance `t` and face when it enters in front
/// of the origin (rays starting inside the box report the exit face).
bool intersect(const SceneBox& b, Vec3 origin, Vec3 dir, double& t, int& face, Vec3& local);

/// The boxes of one vehicle (body and cabin, or a truck's cab and cargo box).
void vehicle_boxes(const VehicleSnapshot& v, std::vector<SceneBox>& out);

}  // namespace fvl::sim

#include "fvl/sim/render.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

#include "fvl/sim/rng.hpp"

namespace fvl::sim {
namespace {

using Rgb = std::array<float, 3>;

// A tileable multi-octave value-noise tile with box-filtered mip levels at the same resolution
// (level k averages 2^k x 2^k texels), so a lookup can pick the level of its pixel footprint.
class NoiseTile {
 public:
  static constexpr int kSize = 256, kLevels = 7;
  NoiseTile() {
    Rng rng(0x5eedull);
    std::vector<float> base(kSize * kSize, 0.0f);
    double amp = 1.0, total = 0;
    for (int period = 64; period >= 1; period /= 2) {
      const int n = kSize / period;
      std::vector<float> lattice(static_cast<std::size_t>(n * n));
      for (float& v : lattice) v = static_cast<float>(rng.uniform(-1, 1));
      for (int y = 0; y < kSize; ++y)
        for (int x = 0; x < kSize; ++x) {
          const double fx = static_cast<double>(x) / period, fy = static_cast<double>(y) / period;
          const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
          double tx = fx - x0, ty = fy - y0;
          tx = tx * tx * (3 - 2 * tx);
          ty = ty * ty * (3 - 2 * ty);
          auto L = [&](int i, int j) { return lattice[static_cast<std::size_t>((j % n) * n + (i % n))]; };
          const double v = (1 - ty) * ((1 - tx) * L(x0, y0) + tx * L(x0 + 1, y0)) +
                           ty * ((1 - tx) * L(x0, y0 + 1) + tx * L(x0 + 1, y0 + 1));
          base[static_cast<std::size_t>(y * kSize + x)] += static_cast<float>(amp * v);
        }
      total += amp;
      amp *= 0.72;
    }
    for (float& v : base) v = static_cast<float>(v / total * 1.6);
    levels_[0] = base;
    for (int k = 1; k < kLevels; ++k) {
      // Average of 2x2 of the previous level, offset by its half width: a 2^k box filter.
      const std::vector<float>& p = levels_[k - 1];
      std::vector<float> q(p.size());
      const int o = 1 << (k - 1);
      for (int y = 0; y < kSize; ++y)
        for (int x = 0; x < kSize; ++x) {
          const int x1 = (x + o) & (kSize - 1), y1 = (y + o) & (kSize - 1);
          q[static_cast<std::size_t>(y * kSize + x)] =
              0.25f * (p[static_cast<std::size_t>(y * kSize + x)] + p[static_cast<std::size_t>(y * kSize + x1)] +
                       p[static_cast<std::size_t>(y1 * kSize + x)] + p[static_cast<std::size_t>(y1 * kSize + x1)]);
        }
      levels_[k] = std::move(q);
    }
  }
  /// Bilinear lookup at texel coordinates (u, v) on level `level` (wrapping).
  float at(int level, double u, double v) const {
    const std::vector<float>& t = levels_[static_cast<std::size_t>(level)];
    const double fu = std::floor(u), fv = std::floor(v);
    const float a = static_cast<float>(u - fu), b = static_cast<float>(v - fv);
    const int x0 = static_cast<int>(static_cast<std::int64_t>(fu) & (kSize - 1));
    const int y0 = static_cast<int>(static_cast<std::int64_t>(fv) & (kSize - 1));
    const int x1 = (x0 + 1) & (kSize - 1), y1 = (y0 + 1) & (kSize - 1);
    const float* r0 = t.data() + y0 * kSize;
    const float* r1 = t.data() + y1 * kSize;
    return (1 - b) * ((1 - a) * r0[x0] + a * r0[x1]) + b * ((1 - a) * r1[x0] + a * r1[x1]);
  }
  /// Trilinear: the level of a footprint of `texels` texels per pixel.
  float filtered(double u, double v, double texels) const {
    if (texels <= 1.0) return at(0, u, v);
    const double lod = std::min(std::log2(texels), static_cast<double>(kLevels - 1));
    const int l0 = static_cast<int>(lod);
    const int l1 = std::min(l0 + 1, kLevels - 1);
    const float w = static_cast<float>(lod - l0);
    return (1 - w) * at(l0, u, v) + w * at(l1, u, v);
  }

 private:
  std::array<std::vector<float>, kLevels> levels_;
};

const NoiseTile& noise() {
  static const NoiseTile tile;
  return tile;
}

float smooth_band(double d, double half_width, double footprint) {
  // Coverage of a band |d| < half_width by a pixel of width `footprint` (box-filtered edge).
  const double f = std::max(footprint, 1e-3);
  return static_cast<float>(std::clamp((half_width - std::abs(d)) / f + 0.5, 0.0, 1.0));
}

Rgb mix(const Rgb& a, const Rgb& b, float w) {
  return {a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w, a[2] + (b[2] - a[2]) * w};
}
Rgb scale(const Rgb& a, float k) { return {a[0] * k, a[1] * k, a[2] * k}; }

std::uint32_t hash2(int a, int b) {
  return static_cast<std::uint32_t>(mix64((static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) ^
                                          static_cast<std::uint32_t>(b)));
}
float hash01(int a, int b) { return static_cast<float>(hash2(a, b) & 0xffffff) / 16777216.0f; }

constexpr Rgb kWhitePaint{0.86f, 0.86f, 0.84f}, kYellowPaint{0.88f, 0.70f, 0.18f};

}  // namespace

Rgb ground_color(const World& world, double x, double y, double footprint) {
  const NoiseTile& nz = noise();
  constexpr double kTexel = 0.025;  // metres per noise texel
  const double texels = footprint / kTexel;
  const float grain = nz.filtered(x / kTexel, y / kTexel, texels);
  const float blotch = nz.filtered(x / 0.6 + 71.3, y / 0.6 + 17.9, footprint / 0.6);
  // Which surface: road (any arm's carriageway), sidewalk, or the lots behind.
  enum { Lot, Sidewalk, Road } surface = Lot;
  const Arm* on = nullptr;
  double along = 0, lateral = 0;
  for (const Arm& arm : world.arms) {
    const Vec2 e = arm.dir();
    const double a = x * e.x + y * e.y, l = -x * e.y + y * e.x;
    if (a < -arm.half_right() - Arm::kSidewalkWidth || a > arm.length + 4) continue;
    if (a >= 0 && l <= arm.half_left() && l >= -arm.half_right()) {
      // Inside the junction box every arm's strip overlaps; the arm whose markings show is the
      // one the point lies beyond the junction of.
      if (surface != Road || a > arm.junction) {
        surface = Road;
        on = &arm;
        along = a;
        lateral = l;
      }
    } else if (surface == Lot && a >= 0 && l <= arm.half_left() + Arm::kSidewalkWidth &&
               l >= -arm.half_right() - Arm::kSidewalkWidth) {
      surface = Sidewalk;
      on = &arm;
      along = a;
      lateral = l;
    }
  }
  if (surface == Lot) {
    const Rgb lot{0.30f, 0.33f, 0.22f};
    return scale(lot, 0.8f + 0.35f * grain + 0.25f * blotch);
  }
  if (surface == Sidewalk) {
    const double side = lateral > 0 ? lateral - on->half_left() : -on->half_right() - lateral;
    Rgb c = scale(Rgb{0.62f, 0.61f, 0.58f}, 0.9f + 0.22f * grain + 0.08f * blotch);
    // Slab joints every 1.5 m, and the curb stone along the road.
    const float joint = smooth_band(std::remainder(along, 1.5), 0.02, footprint);
    c = mix(c, Rgb{0.40f, 0.40f, 0.38f}, 0.7f * joint);
    if (side < 0.3) c = mix(c, Rgb{0.75f, 0.74f, 0.70f}, 0.8f);
    return c;
  }
  Rgb c = scale(Rgb{0.33f, 0.33f, 0.34f}, 0.86f + 0.32f * grain + 0.14f * blotch);
  const Arm& a = *on;
  if (along <= a.junction) return c;
  float paint = 0;
  Rgb colour = kWhitePaint;
  const double w = a.lane_width;
  const double in_edge = a.lanes_in * w, out_edge = -a.lanes_out * w;
  if (along >= a.crosswalk_near && along <= a.crosswalk_far) {
    // Zebra crosswalk across the whole carriageway.
    const double stripe = std::remainder(lateral, 1.2);
    paint = std::max(paint, smooth_band(stripe, 0.3, footprint) *
                                smooth_band(along - 0.5 * (a.crosswalk_near + a.crosswalk_far),
                                            0.5 * (a.crosswalk_far - a.crosswalk_near), footprint));
  } else if (along > a.crosswalk_far) {
    if (along > a.stop_line - 0.45 && lateral > 0 && lateral < in_edge)
      paint = std::max(paint, smooth_band(along - (a.stop_line - 0.225), 0.225, footprint));
    if (along > a.stop_line) {
      // Double yellow centre line.
      const float yellow = std::max(smooth_band(lateral - 0.17, 0.06, footprint), smooth_band(lateral + 0.17, 0.06, footprint));
      if (yellow > paint) paint = yellow, colour = kYellowPaint;
      // Dashed lane dividers (3 m paint, 6 m gap), from 3 m behind the stop line.
      const bool dash = std::fmod(along - a.stop_line + 300.0, 9.0) > 6.0;
      if (dash && along > a.stop_line + 3) {
        for (int k = 1; k < a.lanes_in; ++k) paint = std::max(paint, smooth_band(lateral - k * w, 0.07, footprint));
        for (int k = 1; k < a.lanes_out; ++k) paint = std::max(paint, smooth_band(lateral + k * w, 0.07, footprint));
      }
      // Edge lines (between the travel and parking lanes, or near the curb).
      const double e_in = a.parking ? in_edge : a.half_left() - 0.3;
      const double e_out = a.parking ? out_edge : -a.half_right() + 0.3;
      const float edge = std::max(smooth_band(lateral - e_in, 0.07, footprint), smooth_band(lateral - e_out, 0.07, footprint));
      if (edge > paint) paint = edge, colour = kWhitePaint;
    }
  }
  if (paint > 0) {
    const float wear = 0.85f + 0.15f * std::clamp(grain + 0.5f, 0.0f, 1.0f);
    c = mix(c, scale(colour, wear), paint * 0.92f);
  }
  return c;
}

namespace {

struct Shading {
  const World& world;
  const Scene& scene;
  Vec3 sun{0.45, 0.30, 0.84};
  Shading(const World& w, const Scene& s) : world(w), scene(s) {
    const double n = std::sqrt(sun.dot(sun));
    sun = sun * (1.0 / n);
  }

  float light(const SceneBox& b, int face) const {
    Vec3 n;
    const double c = b.cos_theta, s = b.sin_theta;
    switch (face) {
      case 0: n = {c, s, 0}; break;
      case 1: n = {-c, -s, 0}; break;
      case 2: n = {-s, c, 0}; break;
      case 3: n = {s, -c, 0}; break;
      case 4: n = {0, 0, 1}; break;
      default: n = {0, 0, -1}; break;
    }
    return static_cast<float>(0.5 + 0.55 * std::max(0.0, n.dot(sun)));
  }

  // (a, z): horizontal position along the face from its left edge as seen from outside, and
  // height above the box bottom, both metres.
  static void face_coords(const SceneBox& b, int face, const Vec3& l, double& a, double& z) {
    z = l.z + b.hz;
    switch (face) {
      case 0: a = b.hy - l.y; break;
      case 1: a = b.hy + l.y; break;
      case 2: a = b.hx + l.x; break;
      case 3: a = b.hx - l.x; break;
      default: a = l.x + b.hx, z = l.y + b.hy; break;
    }
  }

  Rgb facade(const SceneBox& b, int face, const Vec3& l, double footprint) const {
    const NoiseTile& nz = noise();
    double a, z;
    face_coords(b, face, l, a, z);
    const double ox = (b.style % 97) * 3.1, oy = (b.style % 89) * 2.3;
    const float grain = nz.filtered(a / 0.04 + ox, z / 0.04 + oy, footprint / 0.04);
    const float stain = nz.filtered(a / 0.9 + oy, z / 0.9 + ox, footprint / 0.9);
    Rgb wall = scale(b.color, 0.88f + 0.22f * grain + 0.12f * stain);
    if (face >= 4) return scale(Rgb{0.32f, 0.31f, 0.30f}, 0.9f + 0.2f * grain);
    const int bay = static_cast<int>(std::floor(a / 3.0)), floor_ = static_cast<int>(std::floor(z / 3.3));
    const double fa = a - bay * 3.0, fz = z - floor_ * 3.3;
    float glass = 0;
    if (floor_ == 0) {
      const double sa = std::fmod(a, 6.0);
      if (z > 0.4 && z < 2.8 && sa > 0.4 && sa < 5.4) glass = 1;
    } else if (fa > 0.75 && fa < 2.25 && fz > 0.9 && fz < 2.5) {
      glass = 1;
    }
    if (glass > 0) {
      const float lit = hash01(bay + b.style, floor_);
      Rgb g = lit > 0.85f ? Rgb{0.75f, 0.68f, 0.45f} : Rgb{0.14f + 0.2f * lit, 0.17f + 0.2f * lit, 0.22f + 0.2f * lit};
      g = scale(g, 0.85f + 0.3f * grain);
      // Window frame / mullion.
      if (floor_ > 0 && std::abs(fa - 1.5) < 0.04) g = scale(wall, 0.8f);
      // Far away the windows blur into the wall.
      const float far = static_cast<float>(std::clamp((footprint - 0.4) / 0.8, 0.0, 1.0));
      return mix(g, mix(wall, g, 0.4f), far);
    }
    return wall;
  }

  Rgb vehicle(const SceneBox& b, int face, const Vec3& l, double footprint) const {
    const NoiseTile& nz = noise();
    double a, z;
    face_coords(b, face, l, a, z);
    const double ox = (b.style & 255) * 1.7, oy = ((b.style >> 8) & 255) * 1.3;
    const float grain = nz.filtered(a / 0.02 + ox, z / 0.02 + oy, footprint / 0.02);
    const float cloud = nz.filtered(a / 0.25 + oy, z / 0.25 + ox, footprint / 0.25);
    const Rgb paint = scale(b.color, 0.9f + 0.12f * grain + 0.14f * cloud);
    const Rgb dark{0.05f, 0.05f, 0.06f};
    const double width = (face == 0 || face == 1) ? 2 * b.hy : 2 * b.hx;
    const double zground = z + (b.center.z - b.hz);  // height above the road
    if (b.material == Material::Metal) return scale(b.color, 0.85f + 0.3f * grain);
    if (b.material == Material::Cargo) {
      Rgb c = scale(Rgb{0.86f, 0.86f, 0.84f}, 0.9f + 0.1f * grain + 0.1f * cloud);
      c = mix(c, b.color, 0.35f);
      if (face >= 2 && face <= 3) {
        const float rib = smooth_band(std::remainder(a, 0.6), 0.03, footprint);
        c = mix(c, scale(c, 0.7f), rib);
        if (a > 0.3 * width && a < 0.6 * width && z > 0.35 * 2 * b.hz && z < 0.7 * 2 * b.hz) c = mix(c, b.color, 0.8f);
      } else if (face == 1) {
        if (smooth_band(a - width / 2, 0.03, footprint) > 0.5) c = scale(c, 0.5f);
        if (zground < 1.25 && (a < 0.3 || a > width - 0.3)) c = Rgb{0.7f, 0.05f, 0.04f};
      }
      return c;
    }
    if (b.material == Material::Body) {
      if (face == 4) return scale(paint, 1.05f);
      if (face == 2 || face == 3) {
        // Wheels at 18% and 82% of the length, radius 0.33 m; door seams.
        for (double wc : {0.18 * width, 0.82 * width}) {
          const double dx = a - wc, dz = zground - 0.33;
          const double r2 = dx * dx + dz * dz;
          if (r2 < 0.34 * 0.34) return r2 < 0.18 * 0.18 ? Rgb{0.45f, 0.45f, 0.47f} : scale(dark, 1.0f + grain);
        }
        const float seam = std::max(smooth_band(a - 0.42 * width, 0.01, footprint), smooth_band(a - 0.64 * width, 0.01, footprint));
        Rgb c = mix(paint, scale(paint, 0.55f), seam);
        if (zground < 0.35) c = scale(c, 0.6f);  // sill in shade
        return c;
      }
      // Front and back: lamps at the outer corners, a grille or a plate in the middle.
      const bool front = face == 0;
      const double zrel = z / (2 * b.hz);
      if (zrel > 0.55 && zrel < 0.85 && (a < 0.22 * width || a > 0.78 * width))
        return front ? Rgb{0.92f, 0.92f, 0.86f} : Rgb{0.75f, 0.06f, 0.05f};
      if (front && zrel > 0.25 && zrel < 0.6 && a > 0.3 * width && a < 0.7 * width)
        return scale(dark, 1.5f + 2 * grain);
      if (!front && zrel > 0.3 && zrel < 0.52 && a > 0.4 * width && a < 0.6 * width) return Rgb{0.85f, 0.85f, 0.80f};
      if (zrel < 0.25) return scale(dark, 2.0f + grain);  // bumper
      return paint;
    }
    // Cabin: glass with pillars; roof in paint.
    if (face == 4) return paint;
    const double height = 2 * b.hz;
    Rgb glass = scale(Rgb{0.10f, 0.12f, 0.15f}, 1.0f + 0.6f * cloud + 0.2f * grain);
    if (face == 0 || face == 1) {
      if (b.front_is_cab && face == 0) {
        // Truck cab front: windscreen above, grille and lamps below.
        if (z > 0.55 * height && a > 0.1 * width && a < 0.9 * width) return mix(glass, Rgb{0.5f, 0.6f, 0.7f}, 0.25f);
        if (z < 0.2 * height && (a < 0.2 * width || a > 0.8 * width)) return Rgb{0.9f, 0.9f, 0.85f};
        if (z < 0.5 * height && a > 0.25 * width && a < 0.75 * width) return scale(dark, 1.5f + 2 * grain);
        return paint;
      }
      if (z > 0.12 * height && z < 0.92 * height && a > 0.09 * width && a < 0.91 * width)
        return face == 0 ? mix(glass, Rgb{0.55f, 0.62f, 0.72f}, 0.3f) : glass;
      return paint;
    }
    if (z > 0.15 * height && z < 0.88 * height && a > 0.06 * width && a < 0.94 * width) {
      const bool pillar = std::abs(a - 0.5 * width) < 0.05;
      return pillar ? scale(paint, 0.6f) : glass;
    }
    return paint;
  }

  Rgb signal(const SceneBox& b, int face, const Vec3& l) const {
    if (face != 0) return b.color;
    double a, z;
    face_coords(b, face, l, a, z);
    const double cx = b.hy, r = 0.11;
    const Light state = world.light(b.signal_arm, scene.time);
    const double zs[3] = {0.80, 0.50, 0.20};  // red, yellow, green, as fractions of the height
    const Rgb on[3] = {{1.0f, 0.15f, 0.1f}, {1.0f, 0.75f, 0.1f}, {0.2f, 1.0f, 0.45f}};
    const bool lit[3] = {state == Light::Red, state == Light::Yellow, state == Light::Green};
    for (int k = 0; k < 3; ++k) {
      const double dx = a - cx, dz = z - zs[k] * 2 * b.hz;
      if (dx * dx + dz * dz < r * r) return lit[k] ? on[k] : scale(on[k], 0.18f);
    }
    return b.color;
  }

  Rgb sign(const SceneBox& b, int face, const Vec3& l) const {
    if (face != 0) return Rgb{0.6f, 0.6f, 0.6f};
    double a, z;
    face_coords(b, face, l, a, z);
    const double w = 2 * b.hy, h = 2 * b.hz;
    // An octagon's corners cut away show the sky-coloured pole background: keep it simple, a
    // red plate with a white band.
    if (std::abs(z - h / 2) < 0.09 && std::abs(a - w / 2) < 0.28) return Rgb{0.95f, 0.95f, 0.95f};
    return b.color;
  }

  Rgb box(const SceneBox& b, int face, const Vec3& l, double footprint) const {
    Rgb c;
    switch (b.material) {
      case Material::Facade: c = facade(b, face, l, footprint); break;
      case Material::Signal: return signal(b, face, l);
      case Material::Sign: c = sign(b, face, l); break;
      default: c = vehicle(b, face, l, footprint); break;
    }
    return scale(c, light(b, face));
  }

  Rgb sky(const Vec3& d) const {
    const double elev = std::asin(std::clamp(d.z, -1.0, 1.0));
    const double az = std::atan2(d.y, d.x);
    const float t = static_cast<float>(std::clamp(elev / 0.6, 0.0, 1.0));
    Rgb c = mix(Rgb{0.82f, 0.86f, 0.90f}, Rgb{0.42f, 0.58f, 0.85f}, t);
    const float cl = noise().filtered(az * 160.0, elev * 400.0, 1.0);
    return mix(c, Rgb{0.95f, 0.95f, 0.96f}, std::clamp(cl * 1.4f, 0.0f, 0.8f));
  }
};

inline std::uint8_t to_byte(float v) { return static_cast<std::uint8_t>(std::clamp(v * 255.0f + 0.5f, 0.0f, 255.0f)); }

}  // namespace

void render(const World& world, const Scene& scene, cv::Mat& bgr) {
  const PinholeCamera& K = scene.intrinsics;
  const int W = K.width, H = K.height;
  bgr.create(H, W, CV_8UC3);
  const Shading shade(world, scene);
  const Vec3 C = scene.camera.position;
  const auto& R = scene.camera.R;
  // World direction (unnormalised) of pixel (x, y): R^T [(x + 0.5 - cx)/fx, (y + 0.5 - cy)/fy, 1].
  auto dir_of = [&](int x, int y) {
    const double a = (x + 0.5 - K.cx) / K.fx, b = (y + 0.5 - K.cy) / K.fy;
    return Vec3{R[0] * a + R[3] * b + R[6], R[1] * a + R[4] * b + R[7], R[2] * a + R[5] * b + R[8]};
  };
  // Depth pass: the nearest box per pixel (in units of the unnormalised ray). Boxes never reach
  // below the road, so the ground cannot hide them: only box against box is tested. Nearest boxes
  // first, so a pixel already covered by something nearer than a box's nearest point skips it.
  std::vector<float> depth(static_cast<std::size_t>(W) * H, std::numeric_limits<float>::infinity());
  std::vector<int> owner(static_cast<std::size_t>(W) * H, -1);
  const double max_len = std::sqrt(1 + std::pow(std::max(K.cx, W - K.cx) / K.fx, 2) + std::pow(std::max(K.cy, H - K.cy) / K.fy, 2));
  std::vector<std::pair<double, std::size_t>> order;
  for (std::size_t i = 0; i < scene.boxes.size(); ++i) {
    if (scene.rects[i].empty()) continue;
    const SceneBox& b = scene.boxes[i];
    const Vec3 d = b.center - C;
    const double reach = std::sqrt(b.hx * b.hx + b.hy * b.hy + b.hz * b.hz);
    order.push_back({std::max(0.0, std::sqrt(d.dot(d)) - reach), i});
  }
  std::sort(order.begin(), order.end());
  for (const auto& [nearest, i] : order) {
    const ScreenRect& r = scene.rects[i];
    const float skip = static_cast<float>(nearest / max_len);  // no pixel of this box is nearer
    for (int y = r.y0; y < r.y1; ++y)
      for (int x = r.x0; x < r.x1; ++x) {
        const std::size_t p = static_cast<std::size_t>(y) * W + x;
        if (depth[p] <= skip) continue;
        double t;
        int face;
        Vec3 local;
        if (!intersect(scene.boxes[i], C, dir_of(x, y), t, face, local)) continue;
        if (t < depth[p]) depth[p] = static_cast<float>(t), owner[p] = static_cast<int>(i) * 8 + face;
      }
  }
  // Shading pass.
  for (int y = 0; y < H; ++y) {
    auto* row = bgr.ptr<std::uint8_t>(y);
    for (int x = 0; x < W; ++x) {
      const std::size_t p = static_cast<std::size_t>(y) * W + x;
      const Vec3 d = dir_of(x, y);
      const double len = std::sqrt(d.dot(d));
      Rgb c;
      if (owner[p] >= 0) {
        // The depth pass kept the box and face; the hit point in the box frame follows from t.
        const SceneBox& b = scene.boxes[static_cast<std::size_t>(owner[p] >> 3)];
        const int face = owner[p] & 7;
        const double t = depth[p];
        const Vec3 w = C + d * t - b.center;
        const Vec3 local{w.x * b.cos_theta + w.y * b.sin_theta, -w.x * b.sin_theta + w.y * b.cos_theta, w.z};
        // Footprint on a surface facing the camera: distance / focal length.
        c = shade.box(b, face, local, t * len / K.fx);
      } else if (d.z < -1e-9) {
        const double t = -C.z / d.z;
        const double gx = C.x + d.x * t, gy = C.y + d.y * t;
        const double grazing = std::max(0.02, -d.z / len);
        c = ground_color(world, gx, gy, t * len / (K.fx * std::sqrt(grazing)));
      } else {
        c = shade.sky(d * (1.0 / len));
      }
      row[3 * x + 0] = to_byte(c[2]);
      row[3 * x + 1] = to_byte(c[1]);
      row[3 * x + 2] = to_byte(c[0]);
    }
  }
}

}  // namespace fvl::sim

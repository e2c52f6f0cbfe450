// Monocular visual odometry: the relative-pose core on projected synthetic points, then the whole
// VO on frames ray-traced from a textured road between two textured walls along a known path.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>

#include <opencv2/imgproc.hpp>

#include "fvl/perception/visual_odometry.hpp"

using namespace fvl;
using namespace fvl::perception;

namespace {

constexpr double kDeg = std::numbers::pi / 180;
constexpr double kHeight = 1.5;  // camera above the road, m

Eigen::Matrix3d Ry(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }

// A level road (y = kHeight, camera frame y down) with walls at x = -6 and x = +6.
std::vector<Eigen::Vector3d> scene_points(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-6, 6), uz(3, 40), uy(-3, kHeight);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 300; ++i) pts.push_back({ux(rng), kHeight, uz(rng)});
  for (int i = 0; i < 300; ++i) pts.push_back({i % 2 ? -6.0 : 6.0, uy(rng), uz(rng)});
  return pts;
}

void project(const std::vector<Eigen::Vector3d>& world, const CameraPose& cam, const PinholeCamera& K,
             std::vector<cv::Point2f>& out, std::vector<char>& visible, std::mt19937& rng, double noise) {
  std::normal_distribution<double> n(0, noise);
  out.clear();
  visible.clear();
  for (const auto& p : world) {
    const Eigen::Vector3d c = cam.R.transpose() * (p - cam.C);
    const auto px = K.project(c.x(), c.y(), c.z(), 0.5);
    const bool in = px && (*px)[0] >= 0 && (*px)[0] < K.width && (*px)[1] >= 0 && (*px)[1] < K.height;
    visible.push_back(in);
    // Pixel-index coordinates, as OpenCV's detectors give them: continuous minus 0.5.
    out.push_back(in ? cv::Point2f(float((*px)[0] - 0.5 + n(rng)), float((*px)[1] - 0.5 + n(rng))) : cv::Point2f());
  }
}

double yaw_of(const Eigen::Matrix3d& R) { return std::atan2(-R(0, 2), R(2, 2)); }

// --- a small ray tracer for the image-level test ---------------------------------------------

double hash01(long a, long b) {
  unsigned long h = static_cast<unsigned long>(a) * 73856093UL ^ static_cast<unsigned long>(b) * 19349663UL;
  h ^= h >> 13;
  h *= 0x5bd1e995UL;
  h ^= h >> 15;
  return double(h & 0xffff) / 65535.0;
}

// Texture of random grey squares of 0.2 m with a coarser pattern over it.
double texture(double a, double b) {
  const double fine = hash01(long(std::floor(a / 0.2)), long(std::floor(b / 0.2)));
  const double coarse = hash01(long(std::floor(a / 1.1)) + 1000, long(std::floor(b / 1.1)));
  return 0.65 * fine + 0.35 * coarse;
}

cv::Mat render(const CameraPose& cam, const PinholeCamera& K) {
  cv::Mat img(K.height, K.width, CV_8U);
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      double acc = 0;
      for (int s = 0; s < 9; ++s) {  // 3 x 3 supersampling of the pixel's square [u, u + 1) x [v, v + 1)
        const double x = u + (0.5 + (s % 3)) / 3, y = v + (0.5 + (s / 3)) / 3;
        const Eigen::Vector3d d = cam.R * Eigen::Vector3d((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0);
        double t = 1e9, val = 0.1;  // sky
        if (d.y() > 1e-9) {
          const double tg = (kHeight - cam.C.y()) / d.y();
          if (tg < t) {
            t = tg;
            const Eigen::Vector3d p = cam.C + tg * d;
            val = texture(p.x(), p.z());
          }
        }
        for (double wx : {-6.0, 6.0})
          if (std::abs(d.x()) > 1e-9) {
            const double tw = (wx - cam.C.x()) / d.x();
            if (tw > 0 && tw < t) {
              t = tw;
              const Eigen::Vector3d p = cam.C + tw * d;
              val = texture(p.z() + (wx > 0 ? 500 : 0), p.y());
            }
          }
        acc += val;
      }
      img.at<unsigned char>(v, u) = static_cast<unsigned char>(std::clamp(acc / 9 * 255, 0.0, 255.0));
    }
  cv::GaussianBlur(img, img, {0, 0}, 0.7);  // the optics' blur
  return img;
}

}  // namespace

TEST(RelativeMotion, RecoversRotationDirectionAndGroundScale) {
  const PinholeCamera K = PinholeCamera::from_fov(640, 320, 80);
  const auto world = scene_points(1);
  std::mt19937 rng(2);
  const CameraPose a{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()};
  // 1.2 m forward while turning 3 degrees left: the heading turns to -x.
  const CameraPose b{Ry(-3 * kDeg), {-0.03, 0, 1.2}};
  std::vector<cv::Point2f> pa, pb, qa, qb;
  std::vector<char> va, vb;
  project(world, a, K, pa, va, rng, 0.3);
  project(world, b, K, pb, vb, rng, 0.3);
  for (std::size_t i = 0; i < world.size(); ++i)
    if (va[i] && vb[i]) {
      qa.push_back(pa[i]);
      qb.push_back(pb[i]);
    }
  VoOptions o;
  o.camera_height_m = kHeight;
  const RelativeMotion m = estimate_relative_motion(qa, qb, K, o);
  ASSERT_TRUE(m.ok);
  EXPECT_FALSE(m.still);
  EXPECT_NEAR(yaw_of(m.R), 3 * kDeg, 0.15 * kDeg) << "left turn, positive yaw";
  const Eigen::Vector3d dir = b.C.normalized();
  EXPECT_GT(m.t.dot(dir), std::cos(2 * kDeg));
  ASSERT_TRUE(m.ground_scale.has_value());
  EXPECT_NEAR(*m.ground_scale, b.C.norm(), 0.05 * b.C.norm());
}

TEST(RelativeMotion, StillAndTooFew) {
  const PinholeCamera K = PinholeCamera::from_fov(640, 320, 80);
  std::vector<cv::Point2f> p;
  for (int i = 0; i < 50; ++i) p.push_back({float(10 * i % 600), float(7 * i % 300)});
  VoOptions o;
  const RelativeMotion still = estimate_relative_motion(p, p, K, o);
  EXPECT_TRUE(still.ok && still.still);
  p.resize(10);
  EXPECT_FALSE(estimate_relative_motion(p, p, K, o).ok);
}

TEST(VisualOdometry, RenderedDriveWithATurnAndADarkFrame) {
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  VoOptions o;
  o.camera_height_m = kHeight;
  VisualOdometry vo(K, o);
  // 0.8 m per frame, turning left 1.5 degrees per frame from frame 4 on; frame 7 is black.
  std::vector<CameraPose> truth;
  double heading = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  const int n = 12;
  for (int i = 0; i < n; ++i) {
    if (i > 0) {
      if (i >= 4) heading += 1.5 * kDeg;
      c += Ry(-heading) * Eigen::Vector3d(0, 0, 0.8);
    }
    truth.push_back({Ry(-heading), c});
    cv::Mat frame = render(truth.back(), K);
    if (i == 7) frame.setTo(0);
    vo.add_frame(frame);
  }
  const auto& st = vo.status();
  EXPECT_EQ(st[7].kind, VoFrameStatus::Held) << "a black frame has no features";
  EXPECT_EQ(st[8].kind, VoFrameStatus::Tracked) << "recovered against frame 6";
  const auto est = vo.ground_poses();
  ASSERT_EQ(est.size(), static_cast<std::size_t>(n));
  const double true_yaw = yaw_of(truth.back().R);
  EXPECT_NEAR(est.back().yaw, true_yaw, 1.0 * kDeg);
  // Distance from the ground-plane scale.
  const double true_dist = truth.back().C.norm();
  EXPECT_NEAR(std::hypot(est.back().x, est.back().z), true_dist, 0.1 * true_dist);
  for (int i = 1; i < n; ++i) EXPECT_GT(est[i].x, est[i - 1].x) << "moving forward at frame " << i;
}

TEST(VisualOdometry, OdometryStepLengthSetsTheScale) {
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  VisualOdometry vo(K, VoOptions{});
  for (int i = 0; i < 4; ++i) {
    const CameraPose p{Eigen::Matrix3d::Identity(), {0, 0, 0.5 * i}};
    vo.add_frame(render(p, K), i > 0 ? std::optional<double>(0.5) : std::nullopt);
  }
  const auto g = vo.ground_poses();
  EXPECT_NEAR(g.back().x, 1.5, 0.03);
  EXPECT_NEAR(g.back().z, 0.0, 0.05);
}

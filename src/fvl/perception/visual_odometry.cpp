#include "fvl/perception/visual_odometry.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <optional>
#include <random>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "fvl/core/error.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/roi_pool.hpp"

namespace fvl::perception {

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// The metric length of the translation from the road: a point on the road (n . X = h in the first
// camera's frame, n the road's downward normal) moves by the homography X2 = (R21 + s t21 n^T / h) X1
// for the unit direction t21 and the unknown length s. Each match in the road region gives a
// least-squares s; the road is the largest consistent group (cars and walls give other values), so
// s is a mode: the median, then the median of the values within 15% of it, twice.
std::optional<double> ground_step_length(const std::vector<cv::Point2f>& first, const std::vector<cv::Point2f>& second,
                                         const cv::Matx33d& K, const Eigen::Matrix3d& R21, const Eigen::Vector3d& t21,
                                         double height, const Eigen::Vector3d& n, int width, int height_px) {
  const double fx = K(0, 0), fy = K(1, 1), cx = K(0, 2), cy = K(1, 2);
  std::vector<double> values;
  for (std::size_t i = 0; i < first.size(); ++i) {
    const Eigen::Vector3d x1((first[i].x - cx) / fx, (first[i].y - cy) / fy, 1.0);
    const double along = n.dot(x1);
    // The road region: rays at least 3 degrees below the horizon, the middle 70% of the width.
    if (along < std::sin(3.0 * M_PI / 180.0) * x1.norm()) continue;
    if (std::abs(first[i].x - 0.5 * width) > 0.35 * width || first[i].y < 0.5 * height_px) continue;
    const Eigen::Vector3d a = R21 * x1, b = t21 * (along / height);
    const double u = (second[i].x - cx) / fx, v = (second[i].y - cy) / fy;
    const double c1 = u * b.z() - b.x(), d1 = a.x() - u * a.z();
    const double c2 = v * b.z() - b.y(), d2 = a.y() - v * a.z();
    const double den = c1 * c1 + c2 * c2;
    if (den < 1e-12) continue;
    const double s = (c1 * d1 + c2 * d2) / den;
    if (s > 0 && std::isfinite(s)) values.push_back(s);
  }
  if (values.size() < 8) return std::nullopt;
  double s = median(values);
  for (int iter = 0; iter < 2; ++iter) {
    std::vector<double> near;
    for (double v : values)
      if (std::abs(v - s) < 0.15 * s) near.push_back(v);
    if (near.size() < 6) return std::nullopt;
    s = median(near);
  }
  return s;
}

// The road region: rays at least 2 degrees below the mount's horizon, in the lower half of the
// image and its middle 80% (the road ahead; the plane fit rejects the cars and kerbs in it).
bool in_road_region(const cv::Point2f& p, const cv::Matx33d& K, const Eigen::Vector3d& n0, int width, int height_px) {
  const Eigen::Vector3d x((p.x - K(0, 2)) / K(0, 0), (p.y - K(1, 2)) / K(1, 1), 1.0);
  return n0.dot(x) > std::sin(2.0 * M_PI / 180.0) * x.norm() && std::abs(p.x - 0.5 * width) < 0.4 * width &&
         p.y > 0.5 * height_px;
}

struct RoadPoint {
  Eigen::Vector3d X;  // first camera's frame, unit baseline
  double sigma;       // relative error of its distance to the plane: pixel noise over parallax
};

// Road-region inliers triangulated with the unit baseline (x_second = R21 x_first + t21): the
// midpoint of the two rays' closest approach, kept when in front of both cameras with a parallax
// of at least 0.3 degrees.
std::vector<RoadPoint> triangulate_road(const std::vector<cv::Point2f>& first, const std::vector<cv::Point2f>& second,
                                        const cv::Matx33d& K, const Eigen::Matrix3d& R21, const Eigen::Vector3d& t21,
                                        const Eigen::Vector3d& n0, int width, int height_px) {
  const double fx = K(0, 0), fy = K(1, 1), cx = K(0, 2), cy = K(1, 2);
  std::vector<RoadPoint> out;
  for (std::size_t i = 0; i < first.size(); ++i) {
    if (!in_road_region(first[i], K, n0, width, height_px)) continue;
    const Eigen::Vector3d d1 = Eigen::Vector3d((first[i].x - cx) / fx, (first[i].y - cy) / fy, 1.0).normalized();
    const Eigen::Vector3d d2 = Eigen::Vector3d((second[i].x - cx) / fx, (second[i].y - cy) / fy, 1.0).normalized();
    const Eigen::Vector3d r1 = R21 * d1;
    const double parallax = std::acos(std::clamp(r1.dot(d2), -1.0, 1.0));
    if (parallax < 0.3 * M_PI / 180.0) continue;
    Eigen::Matrix<double, 3, 2> A;
    A.col(0) = r1;
    A.col(1) = -d2;
    const Eigen::Vector2d lambda = (A.transpose() * A).ldlt().solve(-A.transpose() * t21);
    if (!(lambda(0) > 0) || !(lambda(1) > 0)) continue;
    const Eigen::Vector3d X1 = lambda(0) * d1, X2in1 = R21.transpose() * (lambda(1) * d2 - t21);
    out.push_back({0.5 * (X1 + X2in1), (1.0 / fx) / parallax});
  }
  return out;
}

double point_weight(double sigma) { return 1.0 / (sigma * sigma); }

// n . X = d: weighted least squares over the points (weights 1 / sigma^2), the normal the
// smallest principal axis, oriented downwards like n0.
std::optional<Eigen::Vector4d> weighted_plane(const std::vector<RoadPoint>& pts, const std::vector<int>& idx,
                                              const Eigen::Vector3d& n0) {
  if (idx.size() < 3) return std::nullopt;
  double W = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i : idx) {
    const double w = point_weight(pts[i].sigma);
    W += w;
    c += w * pts[i].X;
  }
  c /= W;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (int i : idx) {
    const double w = point_weight(pts[i].sigma);
    const Eigen::Vector3d d = pts[i].X - c;
    C += w * d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  Eigen::Vector3d n = es.eigenvectors().col(0);
  if (n.dot(n0) < 0) n = -n;
  const double d = n.dot(c);
  if (!(d > 0)) return std::nullopt;
  return Eigen::Vector4d(n.x(), n.y(), n.z(), d);
}

// The points within their error of the plane n . X = d (relative: |n . X / d - 1| < 3 sigma, at
// least 4%).
std::vector<int> plane_inliers(const std::vector<RoadPoint>& pts, const Eigen::Vector3d& n, double d) {
  std::vector<int> in;
  for (int i = 0; i < static_cast<int>(pts.size()); ++i)
    if (std::abs(n.dot(pts[i].X) / d - 1) < std::max(0.04, 3 * pts[i].sigma)) in.push_back(i);
  return in;
}

// RANSAC over three-point planes whose normal is within 12 degrees of n0 (a wall, a car's back or
// a kerb is not the road), the support weighted by each point's accuracy, then two rounds of
// weighted least squares on the inliers. Deterministic (a fixed seed): the same frames give the
// same poses.
std::optional<Eigen::Vector4d> fit_road_plane(const std::vector<RoadPoint>& pts, const Eigen::Vector3d& n0) {
  const int n = static_cast<int>(pts.size());
  if (n < 10) return std::nullopt;
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> pick(0, n - 1);
  const double cos_max = std::cos(12.0 * M_PI / 180.0);
  double best_score = 0;
  Eigen::Vector4d best;
  for (int it = 0; it < 150; ++it) {
    const int a = pick(rng), b = pick(rng), c = pick(rng);
    if (a == b || b == c || a == c) continue;
    Eigen::Vector3d nn = (pts[b].X - pts[a].X).cross(pts[c].X - pts[a].X);
    if (nn.norm() < 1e-12) continue;
    nn.normalize();
    if (nn.dot(n0) < 0) nn = -nn;
    if (nn.dot(n0) < cos_max) continue;
    const double d = nn.dot(pts[a].X);
    if (!(d > 0)) continue;
    double score = 0;
    for (int i : plane_inliers(pts, nn, d)) score += 1.0 / pts[i].sigma;
    if (score > best_score) {
      best_score = score;
      best << nn, d;
    }
  }
  if (best_score == 0) return std::nullopt;
  for (int round = 0; round < 2; ++round) {
    const std::vector<int> in = plane_inliers(pts, best.head<3>(), best(3));
    if (in.size() < 8) return std::nullopt;
    const auto refit = weighted_plane(pts, in, n0);
    if (!refit || refit->head<3>().dot(n0) < cos_max) return std::nullopt;
    best = *refit;
  }
  return best;
}

// The plane's distance along the normal n (the pooled one): the weighted median of n . X over
// the points near the plane.
std::optional<double> plane_distance(const std::vector<RoadPoint>& pts, const Eigen::Vector3d& n, double d0) {
  std::vector<std::pair<double, double>> v;  // value, weight
  double W = 0;
  for (int i : plane_inliers(pts, n, d0)) {
    const double w = point_weight(pts[i].sigma);
    v.push_back({n.dot(pts[i].X), w});
    W += w;
  }
  if (v.size() < 8) return std::nullopt;
  std::sort(v.begin(), v.end());
  double acc = 0;
  for (const auto& [value, w] : v)
    if ((acc += w) >= 0.5 * W) return value;
  return v.back().first;
}

}  // namespace

VoOptions parse_vo_method(const std::string& name, VoOptions base, const std::string& where) {
  const auto dash = name.find('-');
  const std::string tracker = name.substr(0, dash), scale = dash == std::string::npos ? "" : name.substr(dash + 1);
  const auto unknown = [&] {
    return InputError(where, "unknown VO method '" + name +
                                 "' (klt-plane, klt-homography, orb-plane, orb-homography, flow-plane, flow-homography)");
  };
  if (tracker == "klt") base.tracker = VoTracker::Klt;
  else if (tracker == "orb") base.tracker = VoTracker::Orb;
  else if (tracker == "flow") base.tracker = VoTracker::Flow;
  else throw unknown();
  if (scale == "plane") base.scale = VoScale::RoadPlane;
  else if (scale == "homography") base.scale = VoScale::PairHomography;
  else throw unknown();
  return base;
}

std::string vo_method_name(const VoOptions& o) {
  const char* tracker = o.tracker == VoTracker::Klt ? "klt" : o.tracker == VoTracker::Orb ? "orb" : "flow";
  return std::string(tracker) + (o.scale == VoScale::RoadPlane ? "-plane" : "-homography");
}

RelativeMotion estimate_relative_motion(const std::vector<cv::Point2f>& first, const std::vector<cv::Point2f>& second,
                                        const PinholeCamera& camera, const VoOptions& options,
                                        const std::optional<Eigen::Vector3d>& road_normal) {
  RelativeMotion m;
  const int n = static_cast<int>(std::min(first.size(), second.size()));
  if (n < std::max(options.min_inliers, 5)) return m;
  // Points are in pixel-index coordinates (OpenCV's), the camera's principal point in continuous
  // ones (pixel centres at +0.5).
  const double cx = camera.cx - 0.5, cy = camera.cy - 0.5;
  const cv::Matx33d K(camera.fx, 0, cx, 0, camera.fy, cy, 0, 0, 1);
  const Eigen::Vector3d n0 = level_from_camera(options.pitch_rad).transpose() * Eigen::Vector3d::UnitY();
  // At rest: the background barely moves. The road region's matches move most under any
  // translation and are mostly road, so their median is not fooled by a car passing in front;
  // without enough of them, all matches.
  std::vector<double> disp, road_disp;
  for (int i = 0; i < n; ++i) {
    const double d = std::hypot(second[i].x - first[i].x, second[i].y - first[i].y);
    disp.push_back(d);
    if (in_road_region(first[i], K, n0, camera.width, camera.height)) road_disp.push_back(d);
  }
  if (median(road_disp.size() >= 10 ? road_disp : disp) < options.still_px) {
    m.ok = m.still = true;
    m.inliers = n;
    return m;
  }
  cv::Mat mask;
  cv::Mat E = cv::findEssentialMat(first, second, K, cv::RANSAC, 0.999, options.ransac_threshold_px, mask);
  if (E.empty() || E.rows < 3) return m;
  if (E.rows > 3) E = E.rowRange(0, 3).clone();  // several solutions: the best-supported first
  cv::Mat R, t;
  const int inliers = cv::recoverPose(E, first, second, K, R, t, mask);
  m.inliers = inliers;
  if (inliers < options.min_inliers) return m;
  Eigen::Matrix3d R21;  // x_second = R21 x_first + t21
  Eigen::Vector3d t21;
  cv::cv2eigen(R, R21);
  cv::cv2eigen(t, t21);
  t21.normalize();
  m.R = R21.transpose();
  m.t = -(R21.transpose() * t21);
  m.ok = true;

  std::vector<cv::Point2f> a, b;
  for (int i = 0; i < n; ++i)
    if (mask.at<unsigned char>(i)) {
      a.push_back(first[i]);
      b.push_back(second[i]);
    }
  if (options.scale == VoScale::PairHomography) {
    m.ground_scale = ground_step_length(a, b, K, R21, t21, options.camera_height_m, n0, camera.width, camera.height);
    return m;
  }
  const std::vector<RoadPoint> road = triangulate_road(a, b, K, R21, t21, n0, camera.width, camera.height);
  const auto plane = fit_road_plane(road, road_normal.value_or(n0));
  if (!plane) return m;
  m.road_plane = plane;
  m.road_points = static_cast<int>(plane_inliers(road, plane->head<3>(), (*plane)(3)).size());
  // The step length with the normal pooled over the last frames and this one.
  Eigen::Vector3d normal = plane->head<3>();
  if (road_normal) normal = (*road_normal * std::max(1, options.scale_window - 1) + normal).normalized();
  // Drawn towards the mount's normal: one pair's fit leans with its pose error (a pitch error of
  // the rotation tilts the triangulated road), the mount's misses the slope and the car's pitch.
  const double prior = std::clamp(options.normal_prior, 0.0, 1.0);
  normal = ((1 - prior) * normal + prior * n0).normalized();
  const auto d = plane_distance(road, normal, (*plane)(3));
  if (d && *d > 0) m.ground_scale = options.camera_height_m / *d;
  return m;
}

// ---------------------------------------------------------------------------------------------

struct VisualOdometry::Impl {
  cv::Ptr<cv::ORB> orb;
  cv::BFMatcher matcher{cv::NORM_HAMMING};
  // The reference frame: the last frame registered.
  std::vector<cv::KeyPoint> ref_keys;
  cv::Mat ref_desc, ref_gray;
  std::vector<cv::Point2f> ref_corners;  // KLT, Flow
  std::vector<cv::Mat> ref_pyramid;      // KLT
  std::vector<cv::Point2f> ref_carried;  // Flow: the reference corners carried to the last frame
  std::vector<unsigned char> ref_alive;  // Flow: still inside the image
  std::optional<FlowEstimator> flow;     // Flow without the caller's maps
  cv::Mat previous_gray;                 // Flow without the caller's maps
  int ref_index = 0;
  double travelled_since_ref = 0;  // from odometry step lengths
  bool have_travelled = false;
  // Last good per-frame step, in the previous camera's frame.
  Eigen::Matrix3d step_R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d step_t = Eigen::Vector3d::Zero();
  bool step_known = false;
  std::vector<double> recent_speeds;   // metres per frame from the ground plane (PairHomography)
  std::vector<std::pair<int, double>> speed_window;  // (frame, metres per frame) (RoadPlane)
  std::vector<std::pair<Eigen::Vector3d, int>> normals;  // recent road normals, their support
  double speed = 0;                    // current metres per frame
  bool speed_known = false;
  int held = 0;
  cv::Mat road, rest;  // KLT: the road region's mask and its complement
  cv::Rect road_box;
};

namespace {

constexpr int kKltLevels = 3;
const cv::Size kKltWindow(15, 15);

// The road region of an image size as a mask (computed once per VO).
cv::Mat road_mask(const PinholeCamera& camera, const VoOptions& o) {
  const double cx = camera.cx - 0.5, cy = camera.cy - 0.5;
  const cv::Matx33d K(camera.fx, 0, cx, 0, camera.fy, cy, 0, 0, 1);
  const Eigen::Vector3d n0 = level_from_camera(o.pitch_rad).transpose() * Eigen::Vector3d::UnitY();
  cv::Mat road(camera.height, camera.width, CV_8U, cv::Scalar(0));
  for (int y = camera.height / 2; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x)
      if (in_road_region(cv::Point2f(float(x), float(y)), K, n0, camera.width, camera.height)) road.at<unsigned char>(y, x) = 255;
  return road;
}

// Corners for KLT: half of them in the road region (low contrast, but it carries the scale),
// half elsewhere, so the strong corners of trees and buildings do not take them all. The road's
// are searched in its bounding box only.
std::vector<cv::Point2f> detect_corners(const cv::Mat& gray, const cv::Mat& road, const cv::Rect& road_box,
                                        const cv::Mat& rest, const VoOptions& o) {
  std::vector<cv::Point2f> a, b;
  if (road_box.area() > 0) {
    cv::goodFeaturesToTrack(gray(road_box), a, o.corners / 2, 0.001, 8, road(road_box), 3);
    for (cv::Point2f& p : a) p += cv::Point2f(float(road_box.x), float(road_box.y));
  }
  cv::goodFeaturesToTrack(gray, b, o.corners - static_cast<int>(a.size()), 0.001, 8, rest, 3);
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

}  // namespace

std::vector<cv::Point2f> predict_corner_positions(const std::vector<cv::Point2f>& corners, const PinholeCamera& camera,
                                                  const Eigen::Matrix3d& R, const Eigen::Vector3d& C,
                                                  const Eigen::Vector3d& n, double height, cv::Size image) {
  const double cx = camera.cx - 0.5, cy = camera.cy - 0.5;
  std::vector<cv::Point2f> guess;
  guess.reserve(corners.size());
  for (const cv::Point2f& p : corners) {
    const Eigen::Vector3d x((p.x - cx) / camera.fx, (p.y - cy) / camera.fy, 1.0);
    const double along = n.dot(x);
    Eigen::Vector3d X = along > 0.02 ? Eigen::Vector3d(x * height / along) : Eigen::Vector3d(x * 1e6);
    if (X.z() > 80) X = x * 1e6;  // far: the rotation alone
    const Eigen::Vector3d q = R.transpose() * (X - C);
    cv::Point2f g = p;
    if (q.z() > 0.5) g = cv::Point2f(float(camera.fx * q.x() / q.z() + cx), float(camera.fy * q.y() / q.z() + cy));
    if (!(g.x >= 0 && g.y >= 0 && g.x < image.width && g.y < image.height)) g = p;
    guess.push_back(g);
  }
  return guess;
}

VoMatches match_klt(const std::vector<cv::Mat>& reference_pyramid, const std::vector<cv::Mat>& pyramid,
                    const std::vector<cv::Point2f>& corners, const std::vector<cv::Point2f>& guess, cv::Size image) {
  std::vector<cv::Point2f> fwd = guess, back = corners;
  std::vector<unsigned char> ok_f, ok_b;
  std::vector<float> err;
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.03);
  cv::calcOpticalFlowPyrLK(reference_pyramid, pyramid, corners, fwd, ok_f, err, kKltWindow, kKltLevels, term,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  cv::calcOpticalFlowPyrLK(pyramid, reference_pyramid, fwd, back, ok_b, err, kKltWindow, kKltLevels, term,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  VoMatches m;
  for (std::size_t i = 0; i < fwd.size(); ++i)
    if (ok_f[i] && ok_b[i] && cv::norm(back[i] - corners[i]) < 1.0 && fwd[i].x >= 0 && fwd[i].y >= 0 &&
        fwd[i].x < image.width && fwd[i].y < image.height) {
      m.reference.push_back(corners[i]);
      m.current.push_back(fwd[i]);
    }
  return m;
}

void advance_by_flow(std::vector<cv::Point2f>& points, std::vector<unsigned char>& alive, const cv::Mat& flow) {
  if (flow.type() != CV_32FC2) throw std::invalid_argument("advance_by_flow: needs a CV_32FC2 map");
  alive.resize(points.size(), 1);
  const auto inside = [&](const cv::Point2f& p) {
    return p.x >= 0 && p.y >= 0 && p.x <= flow.cols - 1 && p.y <= flow.rows - 1;
  };
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!alive[i]) continue;
    const cv::Point2f q = points[i];
    if (!inside(q)) {
      alive[i] = 0;
      continue;
    }
    // The map holds p - q at p: solve p = q + flow(p) from p = q + flow(q).
    cv::Point2f p = q;
    bool ok = true;
    for (int it = 0; it < 4 && ok; ++it) {
      if (!inside(p)) {
        ok = false;
        break;
      }
      const cv::Vec2f d = bilinear(flow, p.x, p.y);
      if (!std::isfinite(d[0]) || !std::isfinite(d[1]) || std::abs(d[0]) > 1e9 || std::abs(d[1]) > 1e9) ok = false;
      else p = q + cv::Point2f(d[0], d[1]);
    }
    alive[i] = ok && inside(p);
    points[i] = p;
  }
}

double fit_speed_trend(const std::vector<std::pair<int, double>>& window, int index) {
  std::vector<double> v;
  for (const auto& w : window) v.push_back(w.second);
  if (v.empty()) return 0;
  const double med = median(v);
  double sw = 0, st_ = 0, sv = 0, stt = 0, stv = 0;
  for (const auto& [f, speed] : window)
    if (std::abs(speed - med) < 0.2 * med) {
      const double t = f - index;
      sw += 1, st_ += t, sv += speed, stt += t * t, stv += t * speed;
    }
  double estimate = med;
  if (sw >= 3 && sw * stt - st_ * st_ > 1e-9) {
    const double slope = (sw * stv - st_ * sv) / (sw * stt - st_ * st_);
    estimate = (sv - slope * st_) / sw;
  } else if (sw > 0) {
    estimate = sv / sw;
  }
  // The trend may not leave the range of the measurements by more than a tenth.
  const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
  return std::clamp(estimate, 0.9 * *lo, 1.1 * *hi);
}

VisualOdometry::VisualOdometry(const PinholeCamera& camera, VoOptions options)
    : camera_(camera), options_(options), impl_(std::make_unique<Impl>()) {
  if (options_.tracker == VoTracker::Orb) impl_->orb = cv::ORB::create(options_.features);
  if (options_.tracker != VoTracker::Orb) {
    impl_->road = road_mask(camera_, options_);
    impl_->road_box = cv::boundingRect(impl_->road);
    cv::bitwise_not(impl_->road, impl_->rest);
  }
  impl_->speed = options_.initial_step_m;
}
VisualOdometry::~VisualOdometry() = default;
VisualOdometry::VisualOdometry(VisualOdometry&&) noexcept = default;
VisualOdometry& VisualOdometry::operator=(VisualOdometry&&) noexcept = default;

std::vector<Pose2> VisualOdometry::ground_poses() const { return perception::ground_poses(poses_, options_.pitch_rad); }

// This frame becomes the reference (its corners detected only then: a held frame needs none).
void VisualOdometry::make_reference(const cv::Mat& gray, std::vector<cv::Mat>& pyramid, std::vector<cv::KeyPoint>& keys,
                                    const cv::Mat& desc, int index) {
  Impl& s = *impl_;
  if (options_.tracker == VoTracker::Orb) {
    s.ref_keys = std::move(keys);
    s.ref_desc = desc;
  } else {
    if (gray.size() != s.road.size())
      throw InputError("visual odometry", fmt::format("a frame of {} x {} for a camera of {} x {}", gray.cols, gray.rows,
                                                      s.road.cols, s.road.rows));
    s.ref_corners = detect_corners(gray, s.road, s.road_box, s.rest, options_);
    s.ref_pyramid = pyramid;
    s.ref_carried = s.ref_corners;
    s.ref_alive.assign(s.ref_corners.size(), 1);
  }
  s.ref_gray = gray;
  s.ref_index = index;
  s.travelled_since_ref = 0;
  s.have_travelled = false;
  s.held = 0;
}

// The matches between the reference frame and this one (`gap` frames later).
VoMatches VisualOdometry::match(const cv::Mat& gray, const std::vector<cv::Mat>& pyramid,
                                const std::vector<cv::KeyPoint>& keys, const cv::Mat& desc, int gap) {
  Impl& s = *impl_;
  VoMatches m;
  if (options_.tracker == VoTracker::Klt && s.ref_corners.size() >= 8) {
    // Each corner's start: where the last step (repeated over the gap) takes it.
    Eigen::Matrix3d Rg = Eigen::Matrix3d::Identity();
    Eigen::Vector3d Cg = Eigen::Vector3d::Zero();
    if (s.step_known)
      for (int k = 0; k < gap; ++k) {
        Cg += Rg * s.step_t;
        Rg = Rg * s.step_R;
      }
    const Eigen::Vector3d n = s.normals.empty() ? level_from_camera(options_.pitch_rad).transpose() * Eigen::Vector3d::UnitY()
                                                : s.normals.back().first;
    const auto guess = predict_corner_positions(s.ref_corners, camera_, Rg, Cg, n, options_.camera_height_m, gray.size());
    return match_klt(s.ref_pyramid, pyramid, s.ref_corners, guess, gray.size());
  }
  if (options_.tracker == VoTracker::Flow) {
    for (std::size_t i = 0; i < s.ref_corners.size(); ++i)
      if (s.ref_alive[i]) {
        m.reference.push_back(s.ref_corners[i]);
        m.current.push_back(s.ref_carried[i]);
      }
    return m;
  }
  if (options_.tracker == VoTracker::Orb && !desc.empty() && !s.ref_desc.empty() && keys.size() >= 2 &&
      s.ref_keys.size() >= 2) {
    std::vector<std::vector<cv::DMatch>> knn;
    s.matcher.knnMatch(s.ref_desc, desc, knn, 2);
    for (const auto& k : knn)
      if (k.size() == 2 && k[0].distance < options_.ratio * k[1].distance) {
        m.reference.push_back(s.ref_keys[k[0].queryIdx].pt);
        m.current.push_back(keys[k[0].trainIdx].pt);
      }
    // ORB keypoints sit on their pyramid level's pixel grid; the Lucas-Kanade tracker refines
    // each match to a sub-pixel position from the match as its initial guess, and drops those
    // it cannot follow (they were often wrong matches).
    if (m.reference.size() >= 8 && !s.ref_gray.empty()) {
      std::vector<cv::Point2f> refined = m.current;
      std::vector<unsigned char> ok;
      std::vector<float> err;
      cv::calcOpticalFlowPyrLK(s.ref_gray, gray, m.reference, refined, ok, err, cv::Size(15, 15), 2,
                               cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.01),
                               cv::OPTFLOW_USE_INITIAL_FLOW);
      std::size_t k = 0;
      for (std::size_t i = 0; i < m.reference.size(); ++i)
        if (ok[i] && cv::norm(refined[i] - m.current[i]) < 2.0) {
          m.reference[k] = m.reference[i];
          m.current[k] = refined[i];
          ++k;
        }
      m.reference.resize(k);
      m.current.resize(k);
    }
  }
  return m;
}

// The length of the step to this frame (`gap` frames after the reference), metres: odometry's
// when it gives one, else the road plane's (RoadPlane: the trend of the recent measurements;
// PairHomography: the median of the last three), else the last speed held.
double VisualOdometry::step_length(const RelativeMotion& m, int index, int gap, VoFrameStatus& st) {
  Impl& s = *impl_;
  if (s.have_travelled) return s.travelled_since_ref;
  if (options_.scale == VoScale::PairHomography) {
    if (m.ground_scale) {
      // Median of the last three per-frame measurements: the ground fit has outliers.
      s.recent_speeds.push_back(*m.ground_scale / gap);
      if (s.recent_speeds.size() > 3) s.recent_speeds.erase(s.recent_speeds.begin());
      s.speed = median(s.recent_speeds);
      s.speed_known = true;
      st.scale_from_ground = true;
    }
    return s.speed * gap;  // else hold the last speed (or the initial guess)
  }
  if (m.ground_scale) {
    s.speed_window.push_back({index, *m.ground_scale / gap});
    st.scale_from_ground = true;
  }
  while (!s.speed_window.empty() && s.speed_window.front().first <= index - std::max(1, options_.scale_window))
    s.speed_window.erase(s.speed_window.begin());
  if (!s.speed_window.empty()) {
    // A bad pair is off by far more than the car's acceleration over half a second.
    s.speed = fit_speed_trend(s.speed_window, index);
    s.speed_known = true;
  }
  return s.speed * gap;
}

const CameraPose& VisualOdometry::add_frame(const cv::Mat& image, std::optional<double> step_length_m,
                                            const cv::Mat* causal_flow) {
  Impl& s = *impl_;
  const cv::Mat gray = to_gray8(image);
  std::vector<cv::KeyPoint> keys;
  cv::Mat desc;
  std::vector<cv::Mat> pyramid;
  if (options_.tracker == VoTracker::Klt) cv::buildOpticalFlowPyramid(gray, pyramid, kKltWindow, kKltLevels);
  else if (options_.tracker == VoTracker::Orb) s.orb->detectAndCompute(gray, cv::noArray(), keys, desc);
  const int index = static_cast<int>(poses_.size());
  VoFrameStatus st;

  if (poses_.empty()) {
    poses_.push_back(CameraPose{});
    make_reference(gray, pyramid, keys, desc, index);
    s.previous_gray = gray;
    status_.push_back(st);
    return poses_.back();
  }
  if (options_.tracker == VoTracker::Flow) {
    // The reference's corners carried one frame further, through this frame's map.
    cv::Mat own;
    if (!causal_flow) {
      if (!s.flow) s.flow.emplace();
      own = s.flow->causal_flow(s.previous_gray, gray);
      causal_flow = &own;
    }
    if (causal_flow->size() != gray.size())
      throw InputError("visual odometry", fmt::format("a flow map of {} x {} for a frame of {} x {}", causal_flow->cols,
                                                      causal_flow->rows, gray.cols, gray.rows));
    advance_by_flow(s.ref_carried, s.ref_alive, *causal_flow);
  }
  s.previous_gray = gray;
  if (step_length_m) {
    s.travelled_since_ref += *step_length_m;
    s.have_travelled = true;
  }
  const int gap = index - s.ref_index;

  const VoMatches matches = match(gray, pyramid, keys, desc, gap);
  st.matches = static_cast<int>(matches.reference.size());
  // The road normal pooled over the last frames (RoadPlane), weighted by support.
  std::optional<Eigen::Vector3d> pooled;
  if (!s.normals.empty()) {
    Eigen::Vector3d acc = Eigen::Vector3d::Zero();
    for (const auto& [nn, w] : s.normals) acc += w * nn;
    pooled = acc.normalized();
  }
  const RelativeMotion m = estimate_relative_motion(matches.reference, matches.current, camera_, options_, pooled);
  st.inliers = m.inliers;
  st.road_points = m.road_points;
  const CameraPose& ref_pose = poses_[s.ref_index];

  if (m.ok) {
    CameraPose p;
    if (m.still && !(s.have_travelled && s.travelled_since_ref > 0.05 * gap)) {
      p = ref_pose;
      s.step_R.setIdentity();
      s.step_t.setZero();
      s.step_known = true;
      st.kind = VoFrameStatus::Still;
    } else if (m.still) {
      // Odometry says it moved but the image did not: hold the direction, take odometry's length.
      p.R = ref_pose.R;
      const Eigen::Vector3d dir = s.step_t.norm() > 0 ? s.step_t.normalized() : Eigen::Vector3d::UnitZ();
      p.C = ref_pose.C + ref_pose.R * dir * s.travelled_since_ref;
      st.kind = VoFrameStatus::Tracked;
    } else {
      const double length = step_length(m, index, gap, st);
      if (m.road_plane) {
        s.normals.push_back({m.road_plane->head<3>(), std::max(1, m.road_points)});
        if (static_cast<int>(s.normals.size()) > std::max(1, options_.scale_window)) s.normals.erase(s.normals.begin());
      }
      p.R = ref_pose.R * m.R;
      p.C = ref_pose.C + ref_pose.R * m.t * length;
      if (s.have_travelled && gap > 0) s.speed = length / gap;
      // Per-frame step for holding: the rotation's angle divided by the gap.
      const Eigen::AngleAxisd aa(m.R);
      s.step_R = Eigen::AngleAxisd(aa.angle() / gap, aa.axis()).toRotationMatrix();
      s.step_t = m.t * (length / gap);
      s.step_known = true;
      st.kind = VoFrameStatus::Tracked;
    }
    poses_.push_back(p);
    make_reference(gray, pyramid, keys, desc, index);
  } else {
    // Hold: repeat the last step from the previous pose.
    const CameraPose& prev = poses_.back();
    CameraPose p;
    p.R = prev.R * s.step_R;
    p.C = prev.C + prev.R * s.step_t;
    if (step_length_m && s.step_t.norm() > 0) p.C = prev.C + prev.R * s.step_t.normalized() * *step_length_m;
    poses_.push_back(p);
    st.kind = VoFrameStatus::Held;
    // The reference is too old to match: start again here.
    if (++s.held > options_.max_hold) make_reference(gray, pyramid, keys, desc, index);
  }
  status_.push_back(st);
  return poses_.back();
}

}  // namespace fvl::perception

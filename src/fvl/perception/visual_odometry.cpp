#include "fvl/perception/visual_odometry.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>


#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/video/tracking.hpp>

#include "fvl/perception/flow.hpp"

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
                                         double height, double pitch_rad, int width, int height_px) {
  const Eigen::Vector3d n = level_from_camera(pitch_rad).transpose() * Eigen::Vector3d::UnitY();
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

}  // namespace

RelativeMotion estimate_relative_motion(const std::vector<cv::Point2f>& first, const std::vector<cv::Point2f>& second,
                                        const PinholeCamera& camera, const VoOptions& options) {
  RelativeMotion m;
  const int n = static_cast<int>(std::min(first.size(), second.size()));
  if (n < std::max(options.min_inliers, 5)) return m;
  std::vector<double> disp(n);
  for (int i = 0; i < n; ++i) disp[i] = std::hypot(second[i].x - first[i].x, second[i].y - first[i].y);
  if (median(disp) < options.still_px) {
    m.ok = m.still = true;
    m.inliers = n;
    return m;
  }
  // Points are in pixel-index coordinates (OpenCV's), the camera's principal point in continuous
  // ones (pixel centres at +0.5).
  const double cx = camera.cx - 0.5, cy = camera.cy - 0.5;
  const cv::Matx33d K(camera.fx, 0, cx, 0, camera.fy, cy, 0, 0, 1);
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
  m.R = R21.transpose();
  m.t = -(R21.transpose() * t21).normalized();
  m.ok = true;

  std::vector<cv::Point2f> a, b;
  for (int i = 0; i < n; ++i)
    if (mask.at<unsigned char>(i)) {
      a.push_back(first[i]);
      b.push_back(second[i]);
    }
  m.ground_scale = ground_step_length(a, b, K, R21, t21.normalized(), options.camera_height_m, options.pitch_rad,
                                      camera.width, camera.height);
  return m;
}

// ---------------------------------------------------------------------------------------------

struct VisualOdometry::Impl {
  cv::Ptr<cv::ORB> orb;
  cv::BFMatcher matcher{cv::NORM_HAMMING};
  // The reference frame: the last frame registered.
  std::vector<cv::KeyPoint> ref_keys;
  cv::Mat ref_desc, ref_gray;
  int ref_index = 0;
  double travelled_since_ref = 0;  // from odometry step lengths
  bool have_travelled = false;
  // Last good per-frame step, in the previous camera's frame.
  Eigen::Matrix3d step_R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d step_t = Eigen::Vector3d::Zero();
  std::vector<double> recent_speeds;  // metres per frame from the ground plane
  double speed = 0;                    // current metres per frame
  bool speed_known = false;
  int held = 0;
};

VisualOdometry::VisualOdometry(const PinholeCamera& camera, VoOptions options)
    : camera_(camera), options_(options), impl_(std::make_unique<Impl>()) {
  impl_->orb = cv::ORB::create(options_.features);
  impl_->speed = options_.initial_step_m;
}
VisualOdometry::~VisualOdometry() = default;
VisualOdometry::VisualOdometry(VisualOdometry&&) noexcept = default;
VisualOdometry& VisualOdometry::operator=(VisualOdometry&&) noexcept = default;

std::vector<Pose2> VisualOdometry::ground_poses() const { return perception::ground_poses(poses_, options_.pitch_rad); }

const CameraPose& VisualOdometry::add_frame(const cv::Mat& image, std::optional<double> step_length_m) {
  Impl& s = *impl_;
  const cv::Mat gray = to_gray8(image);
  std::vector<cv::KeyPoint> keys;
  cv::Mat desc;
  s.orb->detectAndCompute(gray, cv::noArray(), keys, desc);
  const int index = static_cast<int>(poses_.size());
  VoFrameStatus st;

  if (poses_.empty()) {
    poses_.push_back(CameraPose{});
    s.ref_keys = std::move(keys);
    s.ref_desc = desc;
    s.ref_gray = gray;
    s.ref_index = 0;
    status_.push_back(st);
    return poses_.back();
  }
  if (step_length_m) {
    s.travelled_since_ref += *step_length_m;
    s.have_travelled = true;
  }

  std::vector<cv::Point2f> p_ref, p_cur;
  if (!desc.empty() && !s.ref_desc.empty() && keys.size() >= 2 && s.ref_keys.size() >= 2) {
    std::vector<std::vector<cv::DMatch>> knn;
    s.matcher.knnMatch(s.ref_desc, desc, knn, 2);
    for (const auto& k : knn)
      if (k.size() == 2 && k[0].distance < options_.ratio * k[1].distance) {
        p_ref.push_back(s.ref_keys[k[0].queryIdx].pt);
        p_cur.push_back(keys[k[0].trainIdx].pt);
      }
  }
  // ORB keypoints sit on their pyramid level's pixel grid; the Lucas-Kanade tracker refines
  // each match to a sub-pixel position from the match as its initial guess, and drops those
  // it cannot follow (they were often wrong matches).
  if (p_ref.size() >= 8 && !s.ref_gray.empty()) {
    std::vector<cv::Point2f> refined = p_cur;
    std::vector<unsigned char> ok;
    std::vector<float> err;
    cv::calcOpticalFlowPyrLK(s.ref_gray, gray, p_ref, refined, ok, err, cv::Size(15, 15), 2,
                             cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.01),
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    std::size_t k = 0;
    for (std::size_t i = 0; i < p_ref.size(); ++i)
      if (ok[i] && cv::norm(refined[i] - p_cur[i]) < 2.0) {
        p_ref[k] = p_ref[i];
        p_cur[k] = refined[i];
        ++k;
      }
    p_ref.resize(k);
    p_cur.resize(k);
  }
  st.matches = static_cast<int>(p_ref.size());
  const RelativeMotion m = estimate_relative_motion(p_ref, p_cur, camera_, options_);
  st.inliers = m.inliers;
  const int gap = index - s.ref_index;
  const CameraPose& ref_pose = poses_[s.ref_index];

  if (m.ok) {
    CameraPose p;
    if (m.still) {
      p = ref_pose;
      s.step_R.setIdentity();
      s.step_t.setZero();
      st.kind = VoFrameStatus::Still;
    } else {
      double length;
      if (s.have_travelled) {
        length = s.travelled_since_ref;
      } else if (m.ground_scale) {
        // Median of the last three per-frame measurements: the ground fit has outliers.
        s.recent_speeds.push_back(*m.ground_scale / gap);
        if (s.recent_speeds.size() > 3) s.recent_speeds.erase(s.recent_speeds.begin());
        s.speed = median(s.recent_speeds);
        s.speed_known = true;
        length = s.speed * gap;
        st.scale_from_ground = true;
      } else {
        length = s.speed * gap;  // hold the last speed (or the initial guess)
      }
      p.R = ref_pose.R * m.R;
      p.C = ref_pose.C + ref_pose.R * m.t * length;
      if (s.have_travelled && gap > 0) s.speed = length / gap;
      // Per-frame step for holding: the rotation's angle divided by the gap.
      const Eigen::AngleAxisd aa(m.R);
      s.step_R = Eigen::AngleAxisd(aa.angle() / gap, aa.axis()).toRotationMatrix();
      s.step_t = m.t * (length / gap);
      st.kind = VoFrameStatus::Tracked;
    }
    poses_.push_back(p);
    s.ref_keys = std::move(keys);
    s.ref_desc = desc;
    s.ref_gray = gray;
    s.ref_index = index;
    s.travelled_since_ref = 0;
    s.have_travelled = false;
    s.held = 0;
  } else {
    // Hold: repeat the last step from the previous pose.
    const CameraPose& prev = poses_.back();
    CameraPose p;
    p.R = prev.R * s.step_R;
    p.C = prev.C + prev.R * s.step_t;
    if (step_length_m && s.step_t.norm() > 0) p.C = prev.C + prev.R * s.step_t.normalized() * *step_length_m;
    poses_.push_back(p);
    st.kind = VoFrameStatus::Held;
    if (++s.held > options_.max_hold) {
      // The reference is too old to match: start again from this frame.
      s.ref_keys = std::move(keys);
      s.ref_desc = desc;
      s.ref_gray = gray;
      s.ref_index = index;
      s.travelled_since_ref = 0;
      s.have_travelled = false;
      s.held = 0;
    }
  }
  status_.push_back(st);
  return poses_.back();
}

}  // namespace fvl::perception

#include "fvl/perception/tracker.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "fvl/perception/assignment.hpp"

namespace fvl::perception {

namespace {

using Vec7 = Eigen::Matrix<double, 7, 1>;
using Mat7 = Eigen::Matrix<double, 7, 7>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Mat4 = Eigen::Matrix<double, 4, 4>;
using Mat47 = Eigen::Matrix<double, 4, 7>;

Vec4 to_observation(const Box& b) { return {b.cx, b.cy, b.w * b.h, b.w / b.h}; }

Box from_state(const Vec7& x) {
  // The prediction can drive the area to zero or the aspect negative; such a box has zero size
  // (IoU 0) rather than NaNs.
  const double s = std::max(x(2), 0.0), r = std::max(x(3), 0.0);
  const double w = std::sqrt(s * r);
  const double h = w > 0 ? s / w : 0.0;
  return {x(0), x(1), w, h};
}

}  // namespace

// One object's constant-velocity Kalman filter and its bookkeeping, as in the reference
// KalmanBoxTracker.
struct Sort::Filter {
  Vec7 x;
  Mat7 P, F, Q;
  Mat47 H;
  Mat4 R;
  int id = 0, time_since_update = 0, hits = 0, hit_streak = 0, age = 0;

  Filter(const Box& b, int track_id) : id(track_id) {
    F.setIdentity();
    F(0, 4) = F(1, 5) = F(2, 6) = 1;
    H.setZero();
    H(0, 0) = H(1, 1) = H(2, 2) = H(3, 3) = 1;
    R = Vec4(1, 1, 10, 10).asDiagonal();
    // Unobserved velocities start very uncertain.
    P = (Vec7() << 10, 10, 10, 10, 1e4, 1e4, 1e4).finished().asDiagonal();
    Q = (Vec7() << 1, 1, 1, 1, 1e-2, 1e-2, 1e-4).finished().asDiagonal();
    x.setZero();
    x.head<4>() = to_observation(b);
  }

  Box predict() {
    if (x(6) + x(2) <= 0) x(6) = 0;  // the area cannot shrink below zero
    x = F * x;
    P = F * P * F.transpose() + Q;
    ++age;
    if (time_since_update > 0) hit_streak = 0;
    ++time_since_update;
    return from_state(x);
  }

  void update(const Box& b) {
    time_since_update = 0;
    ++hits;
    ++hit_streak;
    const Vec4 y = to_observation(b) - H * x;
    const Mat4 S = H * P * H.transpose() + R;
    const Eigen::Matrix<double, 7, 4> K = P * H.transpose() * S.inverse();
    x += K * y;
    P = (Mat7::Identity() - K * H) * P;
  }

  Box box() const { return from_state(x); }
};

Sort::Sort(SortOptions options) : options_(options) {
  if (!(options_.iou_threshold >= 0 && options_.iou_threshold <= 1))
    throw std::invalid_argument("SORT: iou_threshold must be in [0, 1]");
  if (options_.min_hits < 0 || options_.max_age < 0)
    throw std::invalid_argument("SORT: min_hits and max_age must be >= 0");
}
Sort::~Sort() = default;
Sort::Sort(Sort&&) noexcept = default;
Sort& Sort::operator=(Sort&&) noexcept = default;

std::vector<int> associate_by_iou(const std::vector<Box>& detections, const std::vector<Box>& predicted,
                                  double iou_threshold) {
  const int nd = static_cast<int>(detections.size()), nt = static_cast<int>(predicted.size());
  std::vector<int> det_to_track(nd, -1);
  if (nd == 0 || nt == 0) return det_to_track;
  std::vector<double> iou_m(static_cast<std::size_t>(nd) * nt), cost(iou_m.size());
  for (int d = 0; d < nd; ++d)
    for (int t = 0; t < nt; ++t) {
      iou_m[d * nt + t] = iou(detections[d], predicted[t]);
      cost[d * nt + t] = -iou_m[d * nt + t];
    }
  const std::vector<int> a = solve_assignment(cost, nd, nt);
  for (int d = 0; d < nd; ++d)
    if (a[d] >= 0 && iou_m[d * nt + a[d]] >= iou_threshold) det_to_track[d] = a[d];
  return det_to_track;
}

std::vector<TrackedObject> Sort::update(const std::vector<Box>& detections_in, const std::vector<double>& scores) {
  if (!scores.empty() && scores.size() != detections_in.size())
    throw std::invalid_argument("SORT: scores and detections differ in number");
  ++frame_count_;
  // Keep the input indices of the detections that pass the score threshold and have a size.
  std::vector<int> input_index;
  std::vector<Box> dets;
  for (std::size_t i = 0; i < detections_in.size(); ++i) {
    const Box& b = detections_in[i];
    if (!b.finite() || b.w <= 0 || b.h <= 0) continue;
    if (!scores.empty() && !(scores[i] >= options_.min_score)) continue;
    input_index.push_back(static_cast<int>(i));
    dets.push_back(b);
  }

  std::vector<Box> predicted;
  predicted.reserve(filters_.size());
  for (auto it = filters_.begin(); it != filters_.end();) {
    const Box p = (*it)->predict();
    if (!p.finite()) {
      it = filters_.erase(it);
      continue;
    }
    predicted.push_back(p);
    ++it;
  }

  const std::vector<int> det_to_track = associate_by_iou(dets, predicted, options_.iou_threshold);
  matched_.clear();
  std::vector<int> detection_of(filters_.size(), -1);
  for (std::size_t d = 0; d < dets.size(); ++d) {
    if (det_to_track[d] < 0) continue;
    filters_[det_to_track[d]]->update(dets[d]);
    detection_of[det_to_track[d]] = static_cast<int>(d);
  }
  for (std::size_t d = 0; d < dets.size(); ++d)
    if (det_to_track[d] < 0) {
      filters_.push_back(std::make_unique<Filter>(dets[d], next_id_++));
      filters_.back()->hits = filters_.back()->hit_streak = 1;  // its creating detection counts
      detection_of.push_back(static_cast<int>(d));
    }

  std::vector<TrackedObject> out;
  std::vector<std::unique_ptr<Filter>> kept;
  for (std::size_t k = 0; k < filters_.size(); ++k) {
    Filter& f = *filters_[k];
    if (f.time_since_update < 1 && detection_of[k] >= 0) {
      const int d = detection_of[k];
      TrackedObject o{f.id, options_.report_detection_box ? dets[d] : f.box(), input_index[d]};
      matched_.push_back(o);
      if (f.hit_streak >= options_.min_hits || frame_count_ <= options_.min_hits) out.push_back(o);
    }
    if (f.time_since_update <= options_.max_age) kept.push_back(std::move(filters_[k]));
  }
  filters_ = std::move(kept);
  std::sort(out.begin(), out.end(), [](const TrackedObject& a, const TrackedObject& b) { return a.id < b.id; });
  std::sort(matched_.begin(), matched_.end(), [](const TrackedObject& a, const TrackedObject& b) { return a.id < b.id; });
  return out;
}

}  // namespace fvl::perception

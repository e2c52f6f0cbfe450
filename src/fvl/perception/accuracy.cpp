#include "fvl/perception/accuracy.hpp"

#include <chrono>
#include <cmath>
#include <map>
#include <numbers>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/data/video_folder.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/perception/roi_pool.hpp"

namespace fvl::perception {

namespace {

bool known(const cv::Vec2f& t) {
  return std::isfinite(t[0]) && std::isfinite(t[1]) && std::abs(t[0]) <= 1e9f && std::abs(t[1]) <= 1e9f;
}

constexpr double kDeg = 180.0 / std::numbers::pi;

}  // namespace

FlowErrorStats& FlowErrorStats::operator+=(const FlowErrorStats& o) {
  frames += o.frames;
  pixels += o.pixels;
  box_pixels += o.box_pixels;
  outliers += o.outliers;
  epe_sum += o.epe_sum;
  box_epe_sum += o.box_epe_sum;
  cells += o.cells;
  cell_epe_sum += o.cell_epe_sum;
  cell_truth_sum += o.cell_truth_sum;
  seconds += o.seconds;
  return *this;
}

void accumulate_flow_error(const cv::Mat& estimate, const cv::Mat& truth, const std::vector<Box>& boxes,
                           const RoiGridSpec& roi, FlowErrorStats& stats) {
  if (estimate.type() != CV_32FC2 || truth.type() != CV_32FC2 || estimate.size() != truth.size())
    throw std::invalid_argument("accumulate_flow_error: expected two CV_32FC2 maps of one size");
  // The vehicles' pixels: the union of the true boxes.
  cv::Mat in_box = cv::Mat::zeros(truth.size(), CV_8U);
  for (const Box& b : boxes) {
    const cv::Point p1(static_cast<int>(std::floor(b.x1())), static_cast<int>(std::floor(b.y1())));
    const cv::Point p2(static_cast<int>(std::ceil(b.x2())) - 1, static_cast<int>(std::ceil(b.y2())) - 1);
    if (p2.x >= p1.x && p2.y >= p1.y) cv::rectangle(in_box, p1, p2, cv::Scalar(1), cv::FILLED);
  }
  for (int y = 0; y < truth.rows; ++y) {
    const cv::Vec2f* e = estimate.ptr<cv::Vec2f>(y);
    const cv::Vec2f* t = truth.ptr<cv::Vec2f>(y);
    const unsigned char* m = in_box.ptr<unsigned char>(y);
    for (int x = 0; x < truth.cols; ++x) {
      if (!known(t[x])) continue;
      const double err = std::hypot(double(e[x][0]) - t[x][0], double(e[x][1]) - t[x][1]);
      const double mag = std::hypot(double(t[x][0]), double(t[x][1]));
      ++stats.pixels;
      stats.epe_sum += err;
      stats.outliers += err > 3.0 && err > 0.05 * mag;
      if (m[x]) {
        ++stats.box_pixels;
        stats.box_epe_sum += err;
      }
    }
  }
  for (const Box& b : boxes) {
    const std::vector<float> oe = roi_pool(estimate, b, roi), ot = roi_pool(truth, b, roi);
    for (std::size_t k = 0; k + 1 < ot.size(); k += 2) {
      stats.cell_epe_sum += std::hypot(double(oe[k]) - ot[k], double(oe[k + 1]) - ot[k + 1]);
      stats.cell_truth_sum += std::hypot(double(ot[k]), double(ot[k + 1]));
      ++stats.cells;
    }
  }
  ++stats.frames;
}

double EgoErrorStats::step_yaw_deg() const { return steps > 0 ? step_yaw_sum / steps * kDeg : 0.0; }
double EgoErrorStats::horizon_yaw_deg() const { return windows > 0 ? horizon_yaw_sum / windows * kDeg : 0.0; }

EgoErrorStats& EgoErrorStats::operator+=(const EgoErrorStats& o) {
  steps += o.steps;
  step_yaw_sum += o.step_yaw_sum;
  step_trans_sum += o.step_trans_sum;
  path_m += o.path_m;
  windows += o.windows;
  horizon_yaw_sum += o.horizon_yaw_sum;
  horizon_pos_sum += o.horizon_pos_sum;
  horizon_true_dist_sum += o.horizon_true_dist_sum;
  end_pos_sum += o.end_pos_sum;
  segments += o.segments;
  segment_err_sum += o.segment_err_sum;
  return *this;
}

EgoErrorStats compare_ego_motion(const std::vector<Pose2>& estimate, const std::vector<Pose2>& truth, int horizon) {
  if (estimate.size() != truth.size())
    throw std::invalid_argument("compare_ego_motion: " + std::to_string(estimate.size()) + " estimated poses for " +
                                std::to_string(truth.size()) + " true ones");
  if (horizon < 1) throw std::invalid_argument("compare_ego_motion: horizon must be at least 1");
  EgoErrorStats s;
  s.horizon = horizon;
  const std::size_t n = truth.size();
  for (std::size_t t = 0; t + 1 < n; ++t) {
    const Pose2 e = relative_motion(estimate[t], estimate[t + 1]), g = relative_motion(truth[t], truth[t + 1]);
    ++s.steps;
    s.step_yaw_sum += std::abs(wrap_angle(e.yaw - g.yaw));
    s.step_trans_sum += std::hypot(e.x - g.x, e.z - g.z);
    s.path_m += std::hypot(g.x, g.z);
  }
  const std::size_t h = static_cast<std::size_t>(horizon);
  for (std::size_t t0 = 0; t0 + h < n; ++t0) {
    const std::vector<Pose2> ee(estimate.begin() + t0, estimate.begin() + t0 + h + 1);
    const std::vector<Pose2> gg(truth.begin() + t0, truth.begin() + t0 + h + 1);
    const Pose2 e = planned_ego_motion(ee).back(), g = planned_ego_motion(gg).back();
    ++s.windows;
    s.horizon_yaw_sum += std::abs(e.yaw - g.yaw);  // accumulated yaws, not wrapped: > pi is an error too
    s.horizon_pos_sum += std::hypot(e.x - g.x, e.z - g.z);
    s.horizon_true_dist_sum += std::hypot(g.x, g.z);
  }
  if (n >= 2) {
    const Pose2 e = relative_motion(estimate.front(), estimate.back()), g = relative_motion(truth.front(), truth.back());
    s.end_pos_sum = std::hypot(e.x - g.x, e.z - g.z);
  }
  // KITTI's devkit (evaluate_odometry.cpp) on the ground plane: the true distance along the path,
  // first frames every 10, for each length the first frame that many metres further.
  std::vector<double> dist(n, 0.0);
  for (std::size_t t = 1; t < n; ++t) dist[t] = dist[t - 1] + std::hypot(truth[t].x - truth[t - 1].x, truth[t].z - truth[t - 1].z);
  for (std::size_t first = 0; first < n; first += 10)
    for (int len = 100; len <= 800; len += 100) {
      std::size_t last = first;
      while (last < n && dist[last] < dist[first] + len) ++last;
      if (last >= n) break;
      const Pose2 e = relative_motion(estimate[first], estimate[last]), g = relative_motion(truth[first], truth[last]);
      ++s.segments;
      s.segment_err_sum += std::hypot(e.x - g.x, e.z - g.z) / len;
    }
  return s;
}

namespace {

namespace fs = std::filesystem;

fs::path need(const fs::path& p, const char* what) {
  if (!fs::exists(p)) throw InputError(p.string(), std::string("no ") + what);
  return p;
}

cv::Mat read_gray(const fs::path& file) {
  cv::Mat img = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
  if (img.empty()) throw InputError(file.string(), "cannot read the image");
  return img;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

VideoAccuracy evaluate_video_accuracy(const fs::path& dir, const AccuracyOptions& options, Progress* progress) {
  VideoAccuracy out;
  out.name = dir.filename().string();
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "no such video folder");
  // The simulator's frames/, or a KITTI odometry sequence's image_0/ (with poses.txt, calib.txt).
  const VideoFolder folder{dir};
  const fs::path frames_dir = folder.frames();
  FrameList frames = list_frames(need(frames_dir, "frames/ folder (or image_0/)"));
  int n = static_cast<int>(frames.files.size());
  if (options.max_frames > 0 && n > options.max_frames) n = options.max_frames;
  if (n < 2) throw InputError(frames_dir.string(), "needs at least two frames");
  out.frames = n;

  // Truth: the motion field per pair (with the boxes per frame), when there is one; the poses.
  // A real sequence (KITTI odometry) has true poses but no true motion field: its flow is not
  // measured, only its ego-motion.
  const fs::path motion = folder.motion();
  out.has_flow = !options.flows.empty() && fs::is_directory(motion);
  std::map<int, std::vector<Box>> boxes;
  if (out.has_flow)
    for (const Detection& d : read_detections(need(folder.truth(), "ground truth (gt.txt)"))) boxes[d.frame].push_back(d.box);
  if (!out.has_flow && !options.vo)
    throw InputError(motion.string(), "no true motion field (motion/: simulate with `write_motion`) and `no_vo`: "
                                      "nothing to measure");

  cv::Mat current = read_gray(frames.files[0]);
  out.width = current.cols;
  out.height = current.rows;
  const auto camera_file = folder.camera();
  const CameraInfo cam = camera_file ? read_camera(*camera_file, out.width, out.height)
                                     : default_camera(out.width, out.height);
  const double pitch = cam.pitch_deg * std::numbers::pi / 180.0;
  std::vector<Pose2> truth;
  if (options.vo) {
    const fs::path poses_file = folder.ego_poses().value_or(dir / VideoFolder::kEgoPoses);
    truth = read_ego_poses(need(poses_file, "true ego poses (ego_poses.txt, or KITTI's poses.txt)"), n, cam.fps, pitch);
  }
  std::vector<Pose2> odometry;
  // odometry.txt only: the odometry the simulator recorded (a CAN log is not compared).
  if (options.vo && fs::exists(dir / VideoFolder::kOdometry)) {
    odometry = read_ego_poses(dir / VideoFolder::kOdometry, n, cam.fps, pitch);
    out.has_odometry = true;
  }

  std::vector<FlowEstimator> estimators;
  if (out.has_flow)
    for (const FlowOptions& f : options.flows) estimators.emplace_back(f);
  out.flow.resize(estimators.size());
  std::vector<VisualOdometry> vos;
  std::vector<double> vo_seconds;
  std::optional<VisualOdometry> vo_scaled;
  if (options.vo) {
    if (options.vo_methods.empty()) throw std::invalid_argument("evaluate_video_accuracy: no VO method");
    for (VoOptions v : options.vo_methods) {
      v.camera_height_m = cam.height_m;
      v.pitch_rad = pitch;
      vos.emplace_back(cam.camera, v);
      if (out.has_odometry && !vo_scaled) vo_scaled.emplace(cam.camera, v);
    }
    vo_seconds.assign(vos.size(), 0.0);
    for (std::size_t k = 0; k < vos.size(); ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      vos[k].add_frame(current);
      vo_seconds[k] += seconds_since(t0);
    }
    if (vo_scaled) vo_scaled->add_frame(current);
  }
  if (progress) progress->advance(1);

  for (int i = 1; i < n; ++i) {
    cv::Mat next = read_gray(frames.files[i]);
    if (next.size() != current.size())
      throw InputError(frames.files[i].string(), fmt::format("image is {} x {}, the first frame {} x {}", next.cols,
                                                             next.rows, out.width, out.height));
    // The map of frame i (data/track.hpp): the motion from frame i-1, on frame i, pooled at i's boxes.
    if (out.has_flow) {
      const fs::path flo = need(motion / (frames.files[i].stem().string() + ".flo"), "true motion field");
      const cv::Mat truth_flow = read_flo(flo);
      if (truth_flow.size() != current.size())
        throw InputError(flo.string(), fmt::format("field is {} x {}, the frames {} x {}", truth_flow.cols,
                                                   truth_flow.rows, out.width, out.height));
      const auto b = boxes.find(frames.numbers[i]);
      const std::vector<Box> none;
      for (std::size_t m = 0; m < estimators.size(); ++m) {
        const auto t0 = std::chrono::steady_clock::now();
        const cv::Mat f = estimators[m].causal_flow(current, next);
        out.flow[m].seconds += seconds_since(t0);
        accumulate_flow_error(f, truth_flow, b == boxes.end() ? none : b->second, options.roi, out.flow[m]);
      }
    }
    if (options.vo) {
      for (std::size_t k = 0; k < vos.size(); ++k) {
        const auto t0 = std::chrono::steady_clock::now();
        vos[k].add_frame(next);
        vo_seconds[k] += seconds_since(t0);
      }
      if (vo_scaled)
        vo_scaled->add_frame(next, std::hypot(odometry[i].x - odometry[i - 1].x, odometry[i].z - odometry[i - 1].z));
    }
    current = std::move(next);
    if (progress) progress->advance(1);
  }

  if (options.vo) {
    out.has_vo = true;
    for (std::size_t k = 0; k < vos.size(); ++k) {
      VideoAccuracy::VoMethod r;
      r.name = vo_method_name(vos[k].options());
      r.errors = compare_ego_motion(vos[k].ground_poses(), truth, options.horizon);
      r.seconds = vo_seconds[k];
      for (const auto& s : vos[k].status()) r.held_frames += s.kind == VoFrameStatus::Held;
      out.vo_methods.push_back(r);
    }
    out.vo = out.vo_methods.front().errors;
    out.vo_seconds = out.vo_methods.front().seconds;
    out.vo_held_frames = out.vo_methods.front().held_frames;
    if (vo_scaled) out.vo_odometry = compare_ego_motion(vo_scaled->ground_poses(), truth, options.horizon);
    if (out.has_odometry) out.odometry = compare_ego_motion(odometry, truth, options.horizon);
  }
  return out;
}

}  // namespace fvl::perception

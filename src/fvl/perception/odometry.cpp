#include "fvl/perception/odometry.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/text.hpp"
#include "fvl/data/kitti.hpp"

namespace fvl::perception {

namespace {

std::vector<std::string> split_fields(const std::string& line, char sep) {
  std::vector<std::string> out;
  if (sep == ' ') {
    std::istringstream ss(line);
    std::string f;
    while (ss >> f) out.push_back(f);
  } else {
    std::string f;
    std::istringstream ss(line);
    while (std::getline(ss, f, sep)) {
      const auto a = f.find_first_not_of(" \t\r"), b = f.find_last_not_of(" \t\r");
      out.push_back(a == std::string::npos ? "" : f.substr(a, b - a + 1));
    }
  }
  return out;
}

// Calls f(fields, where) for each line of a text file that is neither empty nor a '#' comment:
// its fields split at commas when it has one, else at white space; `where` is "file:line".
template <class F>
void for_each_record(const std::filesystem::path& path, F&& f) {
  const std::string text = read_file(path);
  std::istringstream in(text);
  std::string line;
  long n = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    f(split_fields(line, line.find(',') != std::string::npos ? ',' : ' '), at_line(path.string(), n));
  }
}

// A KITTI oxts folder (data/*.txt) or file: lines of 30 numbers.
bool looks_like_oxts(const std::filesystem::path& path) {
  if (std::filesystem::is_directory(path)) return true;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    std::string f;
    int n = 0;
    while (ss >> f) ++n;
    if (n == 0) continue;
    return n == 30;
  }
  return false;
}

// KITTI oxts through fvl::kitti, re-based on the first record so that every odometry source
// starts at (0, 0, 0) (the poses stay in one fixed frame per video, as Track::ego wants).
std::vector<Pose2> read_oxts_poses(const std::filesystem::path& path) {
  return rebase_on_first(kitti::oxts_to_poses(kitti::read_oxts(path)));
}

std::size_t count_fields(const std::string& line) {
  return split_fields(line, line.find(',') != std::string::npos ? ',' : ' ').size();
}

// A KITTI calib file: P2, the rectified left colour camera. The file does not give the mount;
// KITTI's cameras sit 1.65 m above the road, level (the rig of Geiger et al., IJRR 2013).
CameraInfo read_kitti_camera(const std::filesystem::path& path, int width, int height) {
  CameraInfo c;
  c.camera = kitti::read_calib(path).camera(width, height);
  c.fps = 10;
  c.height_m = kKittiCameraHeightM;
  c.pitch_deg = 0;
  c.source = path.string() + " (KITTI P2; camera 1.65 m above the road)";
  return c;
}

bool is_rotation(const Eigen::Matrix3d& R) {
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-3 && R.determinant() > 0;
}

}  // namespace

Eigen::Matrix3d level_from_camera(double pitch_rad) {
  // Camera forward (0, 0, 1) is (0, sin p, cos p) in the level frame (y down): a rotation about x.
  return Eigen::AngleAxisd(-pitch_rad, Eigen::Vector3d::UnitX()).toRotationMatrix();
}

GroundPoses::GroundPoses(double pitch_rad) : L_(level_from_camera(pitch_rad)) {}

Pose2 GroundPoses::add(const CameraPose& p) {
  if (!started_) {
    // Vehicle frame (level, camera axes) in the world: R_v = R_c L^T, centre C (the camera's; the
    // offset between camera and vehicle origin is a constant that relative poses barely feel).
    R0_ = p.R * L_.transpose();
    C0_ = p.C;
  }
  const Eigen::Matrix3d M = R0_.transpose() * p.R * L_.transpose();  // vehicle t in vehicle 0
  const Eigen::Vector3d c = R0_.transpose() * (p.C - C0_);
  // Heading = the vehicle's forward axis M e_z; Pose2 heading is (cos yaw, -sin yaw) in (x, z)
  // = (camera z, camera x), so yaw = atan2(-M(0,2), M(2,2)).
  Pose2 out{std::atan2(-M(0, 2), M(2, 2)), c.z(), c.x()};
  // Unwrapped, so a full turn stays continuous.
  if (started_) out.yaw = last_yaw_ + wrap_angle(out.yaw - last_yaw_);
  started_ = true;
  last_yaw_ = out.yaw;
  return out;
}

std::vector<Pose2> ground_poses(const std::vector<CameraPose>& camera_poses, double pitch_rad) {
  std::vector<Pose2> out;
  out.reserve(camera_poses.size());
  GroundPoses g(pitch_rad);
  for (const CameraPose& p : camera_poses) out.push_back(g.add(p));
  return out;
}

std::vector<Pose2> rebase_on_first(const std::vector<Pose2>& poses) {
  std::vector<Pose2> out;
  out.reserve(poses.size());
  for (const Pose2& p : poses) out.push_back(relative_motion(poses.front(), p));
  // Unwrap, so a full turn stays continuous (world yaws are often wrapped to (-pi, pi]).
  for (std::size_t i = 1; i < out.size(); ++i) out[i].yaw = out[i - 1].yaw + wrap_angle(out[i].yaw - out[i - 1].yaw);
  return out;
}

namespace {

struct GroundPoseLine {
  int frame = 0;
  Pose2 pose;
  std::string where;  ///< file:line
};

// The "frame yaw x z" lines of a ground-pose file, in file order: '#' comment lines and empty
// lines skipped, fields space or comma separated, frames whole numbers within int.
std::vector<GroundPoseLine> read_ground_pose_lines(const std::filesystem::path& path) {
  std::vector<GroundPoseLine> out;
  for_each_record(path, [&](const std::vector<std::string>& f, const std::string& where) {
    if (f.size() != 4) throw InputError(where, fmt::format("expected 'frame yaw x z', got {} fields", f.size()));
    const int frame = parse_integer(f[0], where, "frame");
    out.push_back({frame,
                   {parse_number(f[1], where, "yaw"), parse_number(f[2], where, "x"), parse_number(f[3], where, "z")},
                   where});
  });
  if (out.empty()) throw InputError(path.string(), "no poses in the file");
  return out;
}

}  // namespace

std::vector<Pose2> read_ground_pose_file(const std::filesystem::path& path) {
  std::vector<Pose2> poses;
  int last_frame = 0;
  for (const GroundPoseLine& l : read_ground_pose_lines(path)) {
    if (!poses.empty() && static_cast<long>(l.frame) != static_cast<long>(last_frame) + 1)
      throw InputError(l.where, fmt::format("frame {} follows frame {}: frames must be consecutive", l.frame, last_frame));
    last_frame = l.frame;
    poses.push_back(l.pose);
  }
  return poses;
}

std::map<int, Pose2> read_ego_poses_by_frame(const std::filesystem::path& path) {
  std::map<int, Pose2> out;
  if (looks_like_oxts(path)) {
    // KITTI oxts records are frames 0, 1, ... in order.
    const auto poses = kitti::oxts_to_poses(kitti::read_oxts(path));
    for (std::size_t i = 0; i < poses.size(); ++i) out[static_cast<int>(i)] = poses[i];
    return out;
  }
  for (const GroundPoseLine& l : read_ground_pose_lines(path))
    if (!out.emplace(l.frame, l.pose).second) throw InputError(l.where, fmt::format("frame {} appears twice", l.frame));
  return out;
}

std::vector<CameraPose> read_pose_file(const std::filesystem::path& path) {
  std::vector<CameraPose> poses;
  for_each_record(path, [&](const std::vector<std::string>& f, const std::string& where) {
    std::vector<double> v;
    for (const auto& s : f) v.push_back(parse_number(s, where));
    CameraPose p;
    if (v.size() == 12 || v.size() == 16) {
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) p.R(r, c) = v[r * 4 + c];
        p.C(r) = v[r * 4 + 3];
      }
      if (v.size() == 16 && (std::abs(v[12]) > 1e-9 || std::abs(v[13]) > 1e-9 || std::abs(v[14]) > 1e-9 ||
                             std::abs(v[15] - 1) > 1e-9))
        throw InputError(where, "the last row of a 4x4 pose must be 0 0 0 1");
      if (!is_rotation(p.R)) throw InputError(where, "the 3x3 part is not a rotation matrix");
    } else if (v.size() == 8) {
      const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);  // TUM: qx qy qz qw
      if (std::abs(q.norm() - 1) > 1e-3) throw InputError(where, "the quaternion is not of unit length");
      p.R = q.normalized().toRotationMatrix();
      p.C = {v[1], v[2], v[3]};
    } else {
      throw InputError(where, "expected 12 (3x4), 16 (4x4) or 8 (TUM) numbers, got " + std::to_string(v.size()));
    }
    poses.push_back(p);
  });
  if (poses.empty()) throw InputError(path.string(), "no poses in the file");
  return poses;
}

void write_pose_file(const std::filesystem::path& path, const std::vector<CameraPose>& poses) {
  std::ostringstream out;
  out << std::setprecision(9);
  for (const CameraPose& p : poses) {
    for (int r = 0; r < 3; ++r)
      out << p.R(r, 0) << ' ' << p.R(r, 1) << ' ' << p.R(r, 2) << ' ' << p.C(r) << (r < 2 ? ' ' : '\n');
  }
  write_file_atomic(path, out.str());
}

void write_ground_pose_file(const std::filesystem::path& path, const std::vector<Pose2>& poses, int first_frame) {
  std::ostringstream out;
  out << "# frame yaw x z: ground pose (x forward, z right, metres; yaw positive left, radians), first pose (0, 0, 0)\n";
  out << std::setprecision(9);
  for (std::size_t k = 0; k < poses.size(); ++k)
    out << first_frame + static_cast<long>(k) << ' ' << poses[k].yaw << ' ' << poses[k].x << ' ' << poses[k].z << '\n';
  write_file_atomic(path, out.str());
}

std::vector<CanRecord> read_can_csv(const std::filesystem::path& path) {
  const std::string text = read_file(path);
  std::istringstream in(text);
  std::string line;
  long n = 0;
  int time_col = -1, speed_col = -1, yaw_col = -1;
  double speed_factor = 1, yaw_factor = 1;
  std::size_t columns = 0;
  std::vector<CanRecord> out;
  while (std::getline(in, line)) {
    ++n;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const std::string where = at_line(path.string(), n);
    const std::vector<std::string> f = split_fields(line, ',');
    if (columns == 0) {  // the header
      columns = f.size();
      for (std::size_t i = 0; i < f.size(); ++i) {
        const std::string name = lowercase(f[i]);
        const int col = static_cast<int>(i);
        if (name == "time" || name == "timestamp" || name == "t") time_col = col;
        else if (name == "speed" || name == "speed_mps") { speed_col = col; speed_factor = 1; }
        else if (name == "speed_kmh") { speed_col = col; speed_factor = 1 / 3.6; }
        else if (name == "speed_mph") { speed_col = col; speed_factor = 0.44704; }
        else if (name == "yaw_rate" || name == "yaw_rate_rad") { yaw_col = col; yaw_factor = 1; }
        else if (name == "yaw_rate_deg") { yaw_col = col; yaw_factor = std::numbers::pi / 180; }
      }
      if (time_col < 0 || speed_col < 0 || yaw_col < 0)
        throw InputError(where, "the header must name a time column (time, timestamp, t), a speed column (speed, "
                                "speed_kmh, speed_mph) and a yaw-rate column (yaw_rate, yaw_rate_deg)");
      continue;
    }
    if (f.size() != columns)
      throw InputError(where, "expected " + std::to_string(columns) + " fields, got " + std::to_string(f.size()));
    CanRecord r{parse_number(f[time_col], where), parse_number(f[speed_col], where) * speed_factor,
                parse_number(f[yaw_col], where) * yaw_factor};
    if (!out.empty() && !(r.time > out.back().time))
      throw InputError(where, "timestamps must increase (" + f[time_col] + " after " + std::to_string(out.back().time) + ")");
    out.push_back(r);
  }
  if (out.size() < 2) throw InputError(path.string(), "a CAN log needs at least two records");
  return out;
}

std::vector<Pose2> integrate_can(const std::vector<CanRecord>& records, const std::vector<double>& times) {
  if (records.empty()) return std::vector<Pose2>(times.size());
  // Poses at the record times.
  std::vector<Pose2> at(records.size());
  for (std::size_t i = 1; i < records.size(); ++i) {
    const double dt = records[i].time - records[i - 1].time;
    const double w = 0.5 * (records[i].yaw_rate + records[i - 1].yaw_rate);
    const double v = 0.5 * (records[i].speed + records[i - 1].speed);
    const double mid = at[i - 1].yaw + 0.5 * w * dt;
    // Forward (cos yaw, -sin yaw) in (x, z): a left turn (yaw > 0) moves towards -z.
    at[i] = {at[i - 1].yaw + w * dt, at[i - 1].x + v * dt * std::cos(mid), at[i - 1].z - v * dt * std::sin(mid)};
  }
  std::vector<Pose2> out;
  out.reserve(times.size());
  for (double t : times) {
    const double tc = std::clamp(t, records.front().time, records.back().time);
    auto it = std::upper_bound(records.begin(), records.end(), tc,
                               [](double x, const CanRecord& r) { return x < r.time; });
    std::size_t j = std::min<std::size_t>(std::max<std::ptrdiff_t>(it - records.begin(), 1), records.size() - 1);
    const double a = (tc - records[j - 1].time) / (records[j].time - records[j - 1].time);
    const Pose2 &p = at[j - 1], &q = at[j];
    out.push_back({p.yaw + a * (q.yaw - p.yaw), p.x + a * (q.x - p.x), p.z + a * (q.z - p.z)});
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Intrinsics

CameraInfo default_camera(int width, int height) {
  CameraInfo c;
  c.camera = PinholeCamera::from_fov(width, height, kDefaultHorizontalFovDeg);
  c.source = "default: " + std::to_string(static_cast<int>(kDefaultHorizontalFovDeg)) +
             " deg horizontal field of view, principal point at the centre";
  return c;
}

CameraInfo read_camera(const std::filesystem::path& path, int width, int height) {
  const std::string where = path.string();
  const std::string text = read_file(path);
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos || text[first] != '{')
    return read_kitti_camera(path, width, height);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(where, std::string("not valid JSON: ") + e.what());
  }
  auto number = [&](const char* key, std::optional<double> fallback) -> double {
    if (!j.contains(key)) {
      if (fallback) return *fallback;
      throw InputError(where + ":" + key, "missing");
    }
    if (!j[key].is_number()) throw InputError(where + ":" + key, "must be a number");
    const double v = j[key].get<double>();
    if (!std::isfinite(v)) throw InputError(where + ":" + key, "must be finite");
    return v;
  };
  CameraInfo c;
  c.camera.fx = number("fx", std::nullopt);
  c.camera.fy = number("fy", std::nullopt);
  c.camera.cx = number("cx", std::nullopt);
  c.camera.cy = number("cy", std::nullopt);
  if (c.camera.fx <= 0 || c.camera.fy <= 0) throw InputError(where + ":fx", "focal lengths must be positive");
  auto size = [&](const char* key, int fallback) {
    const double v = number(key, fallback);
    if (v != std::floor(v) || v < 0 || v > 1'000'000)
      throw InputError(where + ":" + key, "must be a whole number of pixels (0 to 1000000), got " +
                                              (j.contains(key) ? j[key].dump() : std::to_string(fallback)));
    return static_cast<int>(v);
  };
  const int w = size("width", width), h = size("height", height);
  if (width > 0 && height > 0 && (w != width || h != height))
    throw InputError(where + ":width", "camera is " + std::to_string(w) + " x " + std::to_string(h) +
                                           " but the frames are " + std::to_string(width) + " x " + std::to_string(height));
  c.camera.width = w;
  c.camera.height = h;
  c.fps = number("fps", 10.0);
  c.height_m = number("camera_height_m", kDefaultCameraHeightM);
  c.pitch_deg = number("pitch_deg", 0.0);
  if (c.fps <= 0) throw InputError(where + ":fps", "must be positive");
  if (c.height_m <= 0) throw InputError(where + ":camera_height_m", "must be positive");
  c.source = where;
  return c;
}

std::vector<Pose2> read_ego_poses(const std::filesystem::path& path, int frames, double fps, double pitch_rad) {
  const std::string where = path.string();
  std::vector<Pose2> poses;
  if (looks_like_oxts(path)) {
    poses = read_oxts_poses(path);
  } else {
    const std::string text = read_file(path);
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
      const auto a = line.find_first_not_of(" \t\r");
      if (a == std::string::npos || line[a] == '#') continue;
      break;
    }
    const bool header = std::any_of(line.begin(), line.end(), [](unsigned char ch) { return std::isalpha(ch) && ch != 'e' && ch != 'E'; });
    if (header) {
      const std::vector<CanRecord> can = read_can_csv(path);
      std::vector<double> times(frames);
      for (int i = 0; i < frames; ++i) times[i] = can.front().time + i / fps;
      if (frames > 0 && times.back() > can.back().time + 0.5 / fps)
        throw InputError(where, "the CAN log ends at " + std::to_string(can.back().time - can.front().time) +
                                    " s, before the last frame (" + std::to_string(times.back() - can.front().time) + " s)");
      return integrate_can(can, times);
    }
    poses = count_fields(line) == 4 ? rebase_on_first(read_ground_pose_file(path))
                                    : ground_poses(read_pose_file(path), pitch_rad);
  }
  if (static_cast<int>(poses.size()) < frames)
    throw InputError(where, "has " + std::to_string(poses.size()) + " poses for " + std::to_string(frames) + " frames");
  poses.resize(frames);
  return poses;
}

}  // namespace fvl::perception

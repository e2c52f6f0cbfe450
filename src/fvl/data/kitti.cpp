#include "fvl/data/kitti.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/text.hpp"

namespace fvl::kitti {
namespace fs = std::filesystem;

namespace {

std::vector<std::string> split_ws(const std::string& line) {
  std::istringstream ss(line);
  std::vector<std::string> out;
  for (std::string tok; ss >> tok;) out.push_back(tok);
  return out;
}

std::string field(const char* name) { return fmt::format("field '{}'", name); }

}  // namespace

std::vector<Label> read_labels(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw InputError(file.string(), "cannot open label file");
  std::vector<Label> out;
  std::string line;
  for (long n = 1; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = at_line(file.string(), n);
    const auto f = split_ws(line);
    if (f.size() != 17 && f.size() != 18)  // 18: with a trailing detection score
      throw InputError(where, fmt::format("expected 17 space-separated fields, got {}", f.size()));
    Label l;
    l.frame = parse_integer(f[0], where, field("frame"));
    l.track_id = parse_integer(f[1], where, field("track_id"));
    l.type = f[2];
    l.truncated = parse_number(f[3], where, field("truncated"));
    l.occluded = parse_integer(f[4], where, field("occluded"));
    l.alpha = parse_number(f[5], where, field("alpha"));
    const double x1 = parse_number(f[6], where, field("x1")), y1 = parse_number(f[7], where, field("y1"));
    const double x2 = parse_number(f[8], where, field("x2")), y2 = parse_number(f[9], where, field("y2"));
    for (int k = 10; k < 17; ++k) parse_number(f[k], where, field("3-D box"));
    if (l.frame < 0) throw InputError(where, "negative frame number");
    if (l.type != "DontCare" && (x2 <= x1 || y2 <= y1))
      throw InputError(where, fmt::format("box has non-positive size: x1 {} y1 {} x2 {} y2 {}", x1, y1, x2, y2));
    l.box = Box::from_corners(x1, y1, x2, y2);
    out.push_back(l);
  }
  return out;
}

PinholeCamera Calib::camera(int width, int height) const {
  PinholeCamera c;
  c.fx = P2[0];
  c.cx = P2[2];
  c.fy = P2[5];
  c.cy = P2[6];
  c.width = width;
  c.height = height;
  return c;
}

Calib read_calib(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw InputError(file.string(), "cannot open calibration file");
  std::string line;
  bool found = false, found_p2 = false;
  Calib c;
  for (long n = 1; std::getline(in, line); ++n) {
    const auto colon = line.find(':');
    // Tracking calib files write "P2: ..."; some write "P2 ..." without the colon.
    auto f = split_ws(colon == std::string::npos ? line : line.substr(0, colon) + " " + line.substr(colon + 1));
    // P2; a KITTI odometry sequence of grey frames only (image_0/) may carry P0 alone: its camera.
    if (f.empty() || (f[0] != "P2" && !(f[0] == "P0" && !found_p2))) continue;
    const std::string where = at_line(file.string(), n);
    if (f.size() != 13) throw InputError(where, fmt::format("{} needs 12 numbers, got {}", f[0], f.size() - 1));
    for (int k = 0; k < 12; ++k) c.P2[k] = parse_number(f[k + 1], where, field(f[0].c_str()));
    if (!(c.P2[0] > 0) || !(c.P2[5] > 0)) throw InputError(where, f[0] + " focal lengths must be positive");
    found = true;
    found_p2 = found_p2 || f[0] == "P2";
  }
  if (!found) throw InputError(file.string(), "no P2 row (the left colour camera's projection), nor P0");
  return c;
}

std::vector<Oxts> read_oxts(const fs::path& path) {
  std::vector<std::pair<fs::path, long>> lines;  // file and line number of each record
  std::vector<std::string> text;
  auto read_lines = [&](const fs::path& file) {
    std::ifstream in(file);
    if (!in) throw InputError(file.string(), "cannot open oxts file");
    std::string line;
    for (long n = 1; std::getline(in, line); ++n) {
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      lines.push_back({file, n});
      text.push_back(line);
    }
  };
  if (fs::is_directory(path)) {
    const fs::path data = fs::is_directory(path / "data") ? path / "data" : path;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(data))
      if (e.path().extension() == ".txt") files.push_back(e.path());
    std::sort(files.begin(), files.end());
    if (files.empty()) throw InputError(data.string(), "no oxts .txt files");
    for (const auto& f : files) read_lines(f);
  } else {
    read_lines(path);
  }
  std::vector<Oxts> out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const std::string where = at_line(lines[i].first.string(), lines[i].second);
    const auto f = split_ws(text[i]);
    if (f.size() < 6) throw InputError(where, fmt::format("an oxts record needs at least 6 fields (lat lon alt roll pitch yaw), got {}", f.size()));
    Oxts o;
    o.lat = parse_number(f[0], where, field("lat"));
    o.lon = parse_number(f[1], where, field("lon"));
    o.alt = parse_number(f[2], where, field("alt"));
    o.roll = parse_number(f[3], where, field("roll"));
    o.pitch = parse_number(f[4], where, field("pitch"));
    o.yaw = parse_number(f[5], where, field("yaw"));
    if (std::abs(o.lat) > 90 || std::abs(o.lon) > 180) throw InputError(where, "latitude/longitude out of range");
    out.push_back(o);
  }
  return out;
}

std::vector<Pose2> oxts_to_poses(const std::vector<Oxts>& records) {
  std::vector<Pose2> poses;
  if (records.empty()) return poses;
  constexpr double kEarthRadius = 6378137.0;  // as KITTI's devkit
  const double pi = std::numbers::pi;
  const double scale = std::cos(records[0].lat * pi / 180.0);
  auto mercator = [&](const Oxts& o, double& east, double& north) {
    east = scale * o.lon * pi * kEarthRadius / 180.0;
    north = scale * kEarthRadius * std::log(std::tan((90.0 + o.lat) * pi / 360.0));
  };
  double e0, n0;
  mercator(records[0], e0, n0);
  for (const auto& o : records) {
    double e, n;
    mercator(o, e, n);
    // World x east, z south: a car heading east (oxts yaw 0) has +x forward and +z to its right.
    poses.push_back({o.yaw, e - e0, -(n - n0)});
  }
  return poses;
}

const std::vector<std::string>& standard_train_sequences() {
  static const std::vector<std::string> s = {"0000", "0002", "0003", "0004", "0005", "0007", "0009", "0011", "0017", "0020"};
  return s;
}

const std::vector<std::string>& standard_validation_sequences() {
  static const std::vector<std::string> s = {"0001", "0006", "0008", "0010", "0012", "0013", "0014", "0015", "0016", "0018", "0019"};
  return s;
}

bool is_kitti_folder(const fs::path& root) { return fs::is_directory(root / "label_02"); }

namespace {

/// Image size of a sequence: from its first image when image_02/ is there.
std::pair<int, int> image_size(const fs::path& root, const std::string& seq, const LoadOptions& opt) {
  const fs::path dir = root / "image_02" / seq;
  if (fs::is_directory(dir)) {
    std::vector<fs::path> images;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().extension() == ".png") images.push_back(e.path());
    if (!images.empty()) {
      const cv::Mat img = cv::imread(std::min_element(images.begin(), images.end())->string(), cv::IMREAD_UNCHANGED);
      if (!img.empty()) return {img.cols, img.rows};
    }
  }
  return {opt.default_width, opt.default_height};
}

std::vector<Pose2> sequence_poses(const fs::path& root, const std::string& seq) {
  for (const fs::path& p : {root / "oxts" / (seq + ".txt"), root / "oxts" / seq})
    if (fs::exists(p)) return oxts_to_poses(read_oxts(p));
  return {};
}

}  // namespace

TrackSet load(const fs::path& root, const LoadOptions& opt) {
  if (!is_kitti_folder(root)) throw InputError(root.string(), "not a KITTI tracking folder: no label_02/");
  std::vector<std::string> seqs = opt.sequences;
  if (seqs.empty()) {
    for (const auto& e : fs::directory_iterator(root / "label_02"))
      if (e.path().extension() == ".txt") seqs.push_back(e.path().stem().string());
    std::sort(seqs.begin(), seqs.end());
  }
  const auto& train = standard_train_sequences();
  const auto& val = standard_validation_sequences();
  TrackSet set;
  for (const auto& seq : seqs) {
    const fs::path label_file = root / "label_02" / (seq + ".txt");
    if (!fs::exists(label_file)) throw InputError(label_file.string(), "label file of sequence " + seq + " does not exist");
    const auto labels = read_labels(label_file);
    const auto [width, height] = image_size(root, seq, opt);
    const auto poses = sequence_poses(root, seq);
    VideoInfo video{seq, width, height, opt.fps, "kitti", Split::Unassigned};
    if (std::find(train.begin(), train.end(), seq) != train.end()) video.split = Split::Train;
    if (std::find(val.begin(), val.end(), seq) != val.end()) video.split = Split::Test;
    std::map<int, Track> tracks;
    for (std::size_t i = 0; i < labels.size(); ++i) {
      const Label& l = labels[i];
      if (l.type == "DontCare" || l.track_id < 0) continue;
      if (!opt.filter.classes.count(l.type)) continue;
      if (l.truncated > opt.filter.max_truncation || l.occluded > opt.filter.max_occlusion) continue;
      Track& t = tracks[l.track_id];
      if (t.frames.empty()) {
        t.video = seq;
        t.id = l.track_id;
        t.label = l.type;
        t.width = width;
        t.height = height;
        t.fps = opt.fps;
      } else if (l.frame <= t.frames.back()) {
        throw InputError(label_file.string(), fmt::format("track {} has frame {} after frame {} (labels must be in frame order, one per frame)",
                                                          l.track_id, l.frame, t.frames.back()));
      }
      t.frames.push_back(l.frame);
      t.boxes.push_back(l.box);
      if (!poses.empty()) {
        if (l.frame >= static_cast<int>(poses.size()))
          throw InputError((root / "oxts" / seq).string(), fmt::format("has {} records but labels reach frame {}", poses.size(), l.frame));
        t.ego.push_back(poses[l.frame]);
      }
    }
    set.videos.push_back(video);
    for (auto& [id, t] : tracks) set.tracks.push_back(std::move(t));
  }
  set.validate(root.string());
  return set;
}

}  // namespace fvl::kitti

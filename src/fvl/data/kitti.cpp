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
#include "fvl/data/detections.hpp"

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

bool blank_or_comment(const std::string& line) {
  const auto first = line.find_first_not_of(" \t\r");
  return first == std::string::npos || line[first] == '#';
}

// KITTI tracking's classes in TrackEval's numbering (its KITTI converter): id k is entry k - 1.
// "Person" is a person sitting (the object benchmark's "Person_sitting").
constexpr std::array<const char*, 9> kKittiClasses = {"Car",     "Van",  "Truck", "Pedestrian", "Person",
                                                      "Cyclist", "Tram", "Misc",  "DontCare"};
// MOT16/17's classes (Milan et al., MOT16, Table 2): id k is entry k - 1. "Car" is KITTI's spelling.
constexpr std::array<const char*, 12> kMotClasses = {
    "Pedestrian", "Person_on_vehicle", "Car",      "Bicycle",  "Motorbike",     "Non_motorized_vehicle",
    "Static_person", "Distractor",     "Occluder", "Occluder_on_the_ground", "Occluder_full", "Reflection"};

std::string mot_class(int id) {
  if (id < 0) return "";  // MOT results carry no class (their 8th field is -1)
  if (id >= 1 && id <= static_cast<int>(kMotClasses.size())) return kMotClasses[static_cast<std::size_t>(id - 1)];
  return fmt::format("MOT class {}", id);
}

}  // namespace

std::string canonical_class(const std::string& name) {
  const std::string low = lowercase(name);
  for (const char* c : kKittiClasses)
    if (lowercase(c) == low) return c;
  return name;
}

const char* to_string(TrackFormat f) {
  switch (f) {
    case TrackFormat::KittiLabels: return "KITTI tracking labels";
    case TrackFormat::KittiResults: return "KITTI tracking results";
    case TrackFormat::Mot: return "MOT Challenge";
  }
  return "?";
}

std::vector<Label> read_labels(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw InputError(file.string(), "cannot open label file");
  std::vector<Label> out;
  std::string line;
  for (long n = 1; std::getline(in, line); ++n) {
    if (blank_or_comment(line)) continue;
    const std::string where = at_line(file.string(), n);
    const auto f = split_ws(line);
    if (f.size() < 17 || f.size() > 19)
      throw InputError(where, fmt::format("expected 17 space-separated fields (frame track_id type truncated occluded "
                                          "alpha x1 y1 x2 y2 h w l X Y Z rotation_y; a tracker's results: 18 with "
                                          "the score, 19 with one more), got {}",
                                          f.size()));
    Label l;
    l.line = n;
    l.frame = parse_integer(f[0], where, field("frame"));
    l.track_id = parse_integer(f[1], where, field("track_id"));
    if (const auto id = to_integer(f[2])) {
      if (*id < 1 || *id > static_cast<int>(kKittiClasses.size()))
        throw InputError(where, fmt::format("field 'type': class id {} is not one of KITTI's 1 to 9 (1 Car, 2 Van, "
                                            "3 Truck, 4 Pedestrian, 5 Person, 6 Cyclist, 7 Tram, 8 Misc, "
                                            "9 DontCare, as TrackEval numbers them); write the class name instead",
                                            *id));
      l.type = kKittiClasses[static_cast<std::size_t>(*id - 1)];
    } else {
      l.type = canonical_class(f[2]);
    }
    l.truncated = parse_number(f[3], where, field("truncated"));
    l.occluded = parse_integer(f[4], where, field("occluded"));
    l.alpha = parse_number(f[5], where, field("alpha"));
    const double x1 = parse_number(f[6], where, field("x1")), y1 = parse_number(f[7], where, field("y1"));
    const double x2 = parse_number(f[8], where, field("x2")), y2 = parse_number(f[9], where, field("y2"));
    for (int k = 10; k < 17; ++k) parse_number(f[k], where, field("3-D box"));
    if (f.size() > 17) l.score = parse_number(f[17], where, field("score"));
    if (f.size() > 18) parse_number(f[18], where, "field 19");
    if (l.frame < 0) throw InputError(where, "negative frame number");
    if (l.type != "DontCare" && (x2 <= x1 || y2 <= y1))
      throw InputError(where, fmt::format("box has non-positive size: x1 {} y1 {} x2 {} y2 {}", x1, y1, x2, y2));
    l.box = Box::from_corners(x1, y1, x2, y2);
    out.push_back(l);
  }
  return out;
}

TrackFile read_track_file(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw InputError(file.string(), "cannot open track file");
  std::string line;
  long n = 1;
  for (; std::getline(in, line); ++n)
    if (!blank_or_comment(line)) break;
  TrackFile out;
  if (!in) return out;  // no data line: a sequence in which the tracker found nothing
  if (line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
  const std::size_t fields = split_ws(line).size();
  if (line.find(',') != std::string::npos || (fields >= 6 && fields <= 10)) {
    out.format = TrackFormat::Mot;
    for (const Detection& d : read_detections(file, DetectionFormat::Mot)) {
      const std::string where = at_line(file.string(), d.line);
      if (d.id < 0)
        throw InputError(where, "track id -1 (a detection, not a track): a track file holds a tracker's output, "
                                "each box with its track id");
      if (d.frame < 1) throw InputError(where, "frame 0: MOT Challenge frames count from 1");
      Label l;
      l.line = d.line;
      l.frame = d.frame - 1;  // KITTI's frames (images, oxts) count from 0
      l.track_id = d.id;
      l.type = mot_class(d.class_id);
      l.truncated = -1;
      l.occluded = -1;
      l.alpha = -10;
      l.box = d.box;
      l.score = d.score;
      out.labels.push_back(l);
    }
  } else if (fields >= 17 && fields <= 19) {
    out.format = fields == 17 ? TrackFormat::KittiLabels : TrackFormat::KittiResults;
    out.labels = read_labels(file);
  } else {
    throw InputError(at_line(file.string(), n),
                     fmt::format("expected a track line, KITTI tracking (17 space-separated fields, 18 with a score, "
                                 "19 with one more) or MOT Challenge (frame,id,x,y,w,h[,score,...]: 6 to 10 "
                                 "comma-separated fields), got {} fields",
                                 fields));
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

/// The oxts of a sequence in `dir` (`<seq>.txt`, or a raw-data `<seq>/` folder), or none.
std::optional<fs::path> oxts_path(const fs::path& dir, const std::string& seq) {
  for (const fs::path& p : {dir / (seq + ".txt"), dir / seq})
    if (fs::exists(p)) return p;
  return std::nullopt;
}

/// The sequences of a folder of track files: the stems of its .txt files.
std::vector<std::string> track_files_in(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".txt" && !fs::is_directory(e.path())) out.push_back(e.path().stem().string());
  return out;
}

std::string count_list(const std::map<std::string, std::size_t>& counts, const char* unnamed) {
  std::vector<std::string> items;
  for (const auto& [name, n] : counts) items.push_back(fmt::format("{} {}", n, name.empty() ? unnamed : name.c_str()));
  return fmt::format("{}", fmt::join(items, ", "));
}

}  // namespace

std::size_t SourceSummary::kept_total() const {
  std::size_t n = 0;
  for (const auto& [c, k] : kept) n += k;
  return n;
}

std::size_t SourceSummary::skipped_total() const {
  std::size_t n = 0;
  for (const auto& [c, k] : skipped) n += k;
  return n;
}

std::string LoadSummary::text() const {
  std::string out;
  for (const SourceSummary& s : sources) {
    std::vector<std::string> formats;
    for (TrackFormat f : s.formats) formats.push_back(to_string(f));
    out += fmt::format("tracks from {}: {} files ({}), {} lines: kept {} boxes ({})", s.folder.string(), s.files,
                       formats.empty() ? "empty" : fmt::format("{}", fmt::join(formats, ", ")), s.lines,
                       s.kept_total(), s.kept.empty() ? "none" : count_list(s.kept, "of unknown class"));
    if (!s.skipped.empty()) out += fmt::format("; skipped {} ({})", s.skipped_total(), count_list(s.skipped, ""));
    out += "\n";
  }
  if (!ego_sequences.empty() || !oxts.empty()) {
    if (ego_sequences.size() == sequences.size())
      out += fmt::format("ego-motion: oxts for every sequence read ({}), from {}\n", sequences.size(), oxts.string());
    else
      out += fmt::format("ego-motion: the oxts of {} of {} sequences ({}), from {}; the others have none, so the "
                         "models that read E need `sequences={}`\n",
                         ego_sequences.size(), sequences.size(), fmt::join(ego_sequences, ", "), oxts.string(),
                         fmt::join(ego_sequences, ","));
  }
  return out;
}

TrackSet load(const fs::path& root, const LoadOptions& opt, LoadSummary* summary) {
  std::vector<fs::path> sources = opt.tracks;
  if (sources.empty()) {
    if (!is_kitti_folder(root))
      throw InputError(root.string(), "not a KITTI tracking folder: no label_02/ (a tracker's results: `tracks=DIR`)");
    sources.push_back(root / "label_02");
  } else if (!fs::is_directory(root)) {
    throw InputError(root.string(), "not a folder: the KITTI folder the tracks belong to (its image_02/, oxts/)");
  }
  for (const auto& s : sources)
    if (!fs::is_directory(s)) throw InputError(s.string(), "not a folder of track files (<sequence>.txt)");
  std::vector<std::string> seqs = opt.sequences;
  if (seqs.empty()) {
    std::set<std::string> all;
    for (const auto& s : sources)
      for (auto& q : track_files_in(s)) all.insert(std::move(q));
    seqs.assign(all.begin(), all.end());
    if (seqs.empty()) throw InputError(sources.front().string(), "no track files (<sequence>.txt)");
  }
  const fs::path oxts_dir = opt.oxts.empty() ? root / "oxts" : opt.oxts;
  if (!opt.oxts.empty() && !fs::is_directory(opt.oxts))
    throw InputError(opt.oxts.string(), "not a folder: expected the oxts folder, <sequence>.txt per sequence "
                                        "(KITTI's data_tracking_oxts/training/oxts/)");
  std::set<std::string> classes;
  for (const auto& c : opt.filter.classes) classes.insert(canonical_class(c));
  const auto& train = standard_train_sequences();
  const auto& val = standard_validation_sequences();
  LoadSummary local;
  LoadSummary& report = summary ? *summary : local;
  report = LoadSummary{};
  report.sequences = seqs;
  if (fs::is_directory(oxts_dir)) report.oxts = oxts_dir;
  for (const auto& s : sources) report.sources.push_back(SourceSummary{s, {}, 0, 0, {}, {}});
  TrackSet set;
  for (const auto& seq : seqs) {
    const auto [width, height] = image_size(root, seq, opt);
    const auto oxts_file = oxts_path(oxts_dir, seq);
    const std::vector<Pose2> poses = oxts_file ? oxts_to_poses(read_oxts(*oxts_file)) : std::vector<Pose2>{};
    if (oxts_file) report.ego_sequences.push_back(seq);
    VideoInfo video{seq, width, height, opt.fps, "kitti", Split::Unassigned};
    if (std::find(train.begin(), train.end(), seq) != train.end()) video.split = Split::Train;
    if (std::find(val.begin(), val.end(), seq) != val.end()) video.split = Split::Test;
    std::map<int, Track> tracks;
    for (std::size_t k = 0; k < sources.size(); ++k) {
      const fs::path file = sources[k] / (seq + ".txt");
      if (!fs::exists(file))
        throw InputError(file.string(), fmt::format("no track file for sequence {}: every track folder must hold "
                                                    "every sequence read (choose them: `sequences`)",
                                                    seq));
      TrackFile tf = read_track_file(file);
      SourceSummary& counts = report.sources[k];
      ++counts.files;
      counts.lines += tf.labels.size();
      if (!tf.labels.empty()) counts.formats.insert(tf.format);
      // A track's boxes in frame order, whatever the file's order (MOT files are often by id).
      std::stable_sort(tf.labels.begin(), tf.labels.end(), [](const Label& a, const Label& b) {
        return a.track_id != b.track_id ? a.track_id < b.track_id : a.frame < b.frame;
      });
      const Label* previous = nullptr;
      for (const Label& l : tf.labels) {
        const std::string reason = l.type == "DontCare"                   ? "DontCare"
                                   : l.track_id < 0                       ? "without a track id"
                                   : !l.type.empty() && !classes.count(l.type) ? "of class " + l.type
                                   : l.truncated > opt.filter.max_truncation
                                       ? fmt::format("truncated more than {}", opt.filter.max_truncation)
                                   : l.occluded > opt.filter.max_occlusion
                                       ? fmt::format("occluded more than {}", opt.filter.max_occlusion)
                                       : "";
        if (!reason.empty()) {
          ++counts.skipped[reason];
          continue;
        }
        if (previous && previous->track_id == l.track_id && previous->frame == l.frame)
          throw InputError(at_line(file.string(), l.line),
                           fmt::format("track {} has a second box in frame {} (the first on line {})", l.track_id,
                                       l.frame, previous->line));
        previous = &l;
        if (sources.size() > 1 && l.track_id >= kTrackIdStride)
          throw InputError(at_line(file.string(), l.line),
                           fmt::format("track id {}: with several track folders, ids must be below {}", l.track_id,
                                       kTrackIdStride));
        const int id = l.track_id + kTrackIdStride * static_cast<int>(k);
        Track& t = tracks[id];
        if (t.frames.empty()) {
          t.video = seq;
          t.id = id;
          t.label = l.type;
          t.width = width;
          t.height = height;
          t.fps = opt.fps;
        }
        t.frames.push_back(l.frame);
        t.boxes.push_back(l.box);
        if (!poses.empty()) {
          if (l.frame >= static_cast<int>(poses.size()))
            throw InputError(oxts_file->string(), fmt::format("has {} records, but {}:{} is in frame {}", poses.size(),
                                                              file.string(), l.line, l.frame));
          t.ego.push_back(poses[static_cast<std::size_t>(l.frame)]);
        }
        ++counts.kept[l.type];
      }
    }
    set.videos.push_back(video);
    for (auto& [id, t] : tracks) set.tracks.push_back(std::move(t));
  }
  if (!opt.oxts.empty() && report.ego_sequences.empty())
    throw InputError(opt.oxts.string(), fmt::format("no oxts for any of the sequences read ({}): expected "
                                                    "<sequence>.txt or <sequence>/",
                                                    fmt::join(seqs, ", ")));
  set.validate(root.string());
  return set;
}

}  // namespace fvl::kitti

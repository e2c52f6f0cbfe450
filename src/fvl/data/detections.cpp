#include "fvl/data/detections.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <map>
#include <string_view>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/text.hpp"

// What is accepted (one record per line; blank lines and lines starting with '#' are skipped; CRLF
// line ends and a UTF-8 byte-order mark are tolerated; fields are separated by commas, with blanks
// around them allowed, or by blanks alone on a line without commas; a trailing comma is ignored;
// integer fields may be written as integral floats, "12.00", as numpy.savetxt does):
//
//   MOT Challenge, 6 to 10 fields, `frame,id,x,y,w,h[,score[,class[,visibility[,unused]]]]`:
//     6   minimal `frame,id,x,y,w,h`
//     7   with the detector score (or, in ground truth, MOT's "consider" flag, 0 = ignore)
//     9   MOT16/17/20 ground truth `...,flag,class,visibility`
//     10  MOT15/16/17 detections and tracker results `...,score,-1,-1,-1` (the last three are
//         the 3-D world coordinates of MOT15, -1 in all 2-D files: -1 reads as class and
//         visibility unknown; the tenth field is not read). MOT15's 3-D files, with real world
//         coordinates there, are not supported (their "class" is not an integer: an error).
//   frame a non-negative integer; id -1 (detection) or a non-negative track id; w, h > 0;
//   class an integer (-1 unknown); visibility in [0, 1] or -1 (unknown).
//
//   KITTI detector output, exactly 15 fields, `frame,type,x1,y1,x2,y2,score,h,w,l,X,Y,Z,ry,alpha`
//   (PointRCNN's in kitti-tracking/pointrcnn_car, docs/DATA.md): frame a non-negative integer,
//   type an integer class code (2 = car), every field finite, x2 >= x1 and y2 >= y1. A box of
//   zero width or height is the detector's 3-D box projected outside the image and clipped to its
//   border (5 of the 48,553 PointRCNN lines, e.g. 0000.txt:614 with x1 = x2 = 1241): such a line
//   is skipped, it holds nothing a tracker could use. A negative size is an error.
//
// Auto takes the format from the first data line's field count; every later line must have the
// same count. Any bad line is an InputError "<file>:<line>: ..." and nothing is returned.

namespace fvl {
namespace {

constexpr int kKittiFields = 15;

std::string_view trim(std::string_view s) {
  const auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; };
  while (!s.empty() && blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && blank(s.back())) s.remove_suffix(1);
  return s;
}

/// The fields of a data line: comma separated when it has a comma, else blank separated.
std::vector<std::string_view> split_fields(std::string_view line) {
  std::vector<std::string_view> out;
  if (line.find(',') != std::string_view::npos) {
    for (std::size_t start = 0;;) {
      const std::size_t comma = line.find(',', start);
      out.push_back(trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    if (out.size() > 1 && out.back().empty()) out.pop_back();  // a trailing comma
    return out;
  }
  for (std::size_t i = 0; i < line.size();) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

/// Parses one line's fields, naming the field at fault in errors.
class FieldReader {
 public:
  FieldReader(const std::vector<std::string_view>& fields, const std::string& where)
      : fields_(fields), where_(where) {}

  double real(std::size_t i, const char* name) const { return parse_number(fields_[i], where_, label(i, name)); }
  int integer(std::size_t i, const char* name) const { return parse_integer(fields_[i], where_, label(i, name)); }

  [[noreturn]] void fail(const std::string& message) const { throw InputError(where_, message); }

 private:
  static std::string label(std::size_t i, const char* name) {
    return "field " + std::to_string(i + 1) + " (" + name + ")";
  }

  const std::vector<std::string_view>& fields_;
  const std::string& where_;
};

/// The shortest text that reads back exactly; plain decimals (no exponent) for the magnitudes of
/// pixels and scores, as every MOT tool expects.
std::string number(double v) {
  char buf[400];
  const double a = std::abs(v);
  const bool plain = v == 0 || (a >= 1e-4 && a < 1e15);
  const auto r = plain ? std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed)
                       : std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

/// MOT line -> detection.
Detection parse_mot(const FieldReader& f, std::size_t n) {
  Detection d;
  d.frame = f.integer(0, "frame");
  if (d.frame < 0) f.fail("frame must be non-negative, got " + std::to_string(d.frame));
  d.id = f.integer(1, "id");
  if (d.id < -1) f.fail("id must be -1 (detection) or a non-negative track id, got " + std::to_string(d.id));
  const double x = f.real(2, "x"), y = f.real(3, "y"), w = f.real(4, "w"), h = f.real(5, "h");
  if (!(w > 0) || !(h > 0)) f.fail("box of non-positive size: w = " + number(w) + ", h = " + number(h));
  d.box = {x + w / 2, y + h / 2, w, h};
  if (n > 6) d.score = f.real(6, "score");
  if (n > 7) {
    d.class_id = f.integer(7, "class");
    if (d.class_id < -1) f.fail("class must be -1 (unknown) or a non-negative class code, got " + std::to_string(d.class_id));
  }
  if (n > 8) {
    d.visibility = f.real(8, "visibility");
    if (d.visibility != -1 && !(d.visibility >= 0 && d.visibility <= 1))
      f.fail("visibility must be in [0, 1] or -1 (unknown), got " + number(d.visibility));
  }
  return d;
}

/// KITTI detector line -> detection; false for a zero-size box (clipped away at the border).
bool parse_kitti(const FieldReader& f, Detection& d) {
  static const char* const kNames[kKittiFields] = {"frame", "type", "x1", "y1", "x2",  "y2", "score", "h",
                                                   "w",     "l",    "X",  "Y",  "Z",  "rotation_y", "alpha"};
  d = Detection{};
  d.frame = f.integer(0, kNames[0]);
  if (d.frame < 0) f.fail("frame must be non-negative, got " + std::to_string(d.frame));
  d.class_id = f.integer(1, kNames[1]);
  double v[kKittiFields];
  for (int i = 2; i < kKittiFields; ++i) v[i] = f.real(i, kNames[i]);  // every field finite
  const double x1 = v[2], y1 = v[3], x2 = v[4], y2 = v[5];
  if (x2 < x1 || y2 < y1)
    f.fail("box with x2 < x1 or y2 < y1: (" + number(x1) + ", " + number(y1) + ", " + number(x2) + ", " + number(y2) + ")");
  if (x2 == x1 || y2 == y1) return false;
  d.box = Box::from_corners(x1, y1, x2, y2);
  d.score = v[6];
  return true;
}

const char* expected_counts(DetectionFormat f) {
  switch (f) {
    case DetectionFormat::Mot: return "6 to 10 (MOT Challenge)";
    case DetectionFormat::KittiDetector: return "15 (KITTI detector)";
    default: return "6 to 10 (MOT Challenge) or 15 (KITTI detector)";
  }
}

}  // namespace

std::vector<Detection> read_detections(const std::filesystem::path& file, DetectionFormat format) {
  const std::string text = read_file(file);
  const std::string name = file.string();
  std::vector<Detection> out;
  std::size_t fields_per_line = 0;  // of the first data line
  std::string_view rest(text);
  if (rest.substr(0, 3) == "\xEF\xBB\xBF") rest.remove_prefix(3);
  std::string where;
  for (long lineno = 1; !rest.empty(); ++lineno) {
    const std::size_t nl = rest.find('\n');
    const std::string_view raw = rest.substr(0, nl);
    rest.remove_prefix(nl == std::string_view::npos ? rest.size() : nl + 1);
    const std::string_view line = trim(raw);
    if (line.empty() || line.front() == '#') continue;

    where = at_line(name, lineno);
    const auto fields = split_fields(line);
    const std::size_t n = fields.size();
    if (fields_per_line == 0) {
      if (format == DetectionFormat::Auto) {
        if (n >= 6 && n <= 10) format = DetectionFormat::Mot;
        else if (n == kKittiFields) format = DetectionFormat::KittiDetector;
      }
      const bool ok = format == DetectionFormat::Mot ? (n >= 6 && n <= 10)
                    : format == DetectionFormat::KittiDetector ? n == kKittiFields
                                                               : false;
      if (!ok)
        throw InputError(where, "expected " + std::string(expected_counts(format)) + " fields, got " +
                                    std::to_string(n));
      fields_per_line = n;
    } else if (n != fields_per_line) {
      throw InputError(where, "expected " + std::to_string(fields_per_line) + " fields like the first data line, got " +
                                  std::to_string(n));
    }

    const FieldReader reader(fields, where);
    if (format == DetectionFormat::Mot) {
      out.push_back(parse_mot(reader, n));
      out.back().line = lineno;
    } else {
      Detection d;
      if (parse_kitti(reader, d)) {
        d.line = lineno;
        out.push_back(d);
      }
    }
  }
  return out;
}

void write_mot(const std::filesystem::path& file, std::vector<Detection> detections) {
  const std::string name = file.string();
  for (std::size_t i = 0; i < detections.size(); ++i) {
    const Detection& d = detections[i];
    const std::string which = "detection " + std::to_string(i) + " (frame " + std::to_string(d.frame) + ")";
    if (!d.box.finite() || !std::isfinite(d.score) || !std::isfinite(d.visibility))
      throw InputError(name, which + ": not finite");
    if (!(d.box.w > 0) || !(d.box.h > 0)) throw InputError(name, which + ": box of non-positive size");
    if (d.frame < 0 || d.id < -1 || d.class_id < -1) throw InputError(name, which + ": negative frame, id or class");
    if (d.visibility != -1 && !(d.visibility >= 0 && d.visibility <= 1))
      throw InputError(name, which + ": visibility outside [0, 1]");
  }
  std::stable_sort(detections.begin(), detections.end(), [](const Detection& a, const Detection& b) {
    return a.frame != b.frame ? a.frame < b.frame : a.id < b.id;
  });
  std::string text;
  text.reserve(detections.size() * 64);
  for (const Detection& d : detections) {
    text += std::to_string(d.frame);
    text += ',';
    text += std::to_string(d.id);
    for (double v : {d.box.x1(), d.box.y1(), d.box.w, d.box.h, d.score}) {
      text += ',';
      text += number(v);
    }
    text += ',';
    text += std::to_string(d.class_id);
    text += ',';
    text += number(d.visibility);
    text += '\n';
  }
  write_file_atomic(file, text);
}

std::vector<Track> tracks_from_detections(const std::vector<Detection>& detections, const VideoInfo& video,
                                          const std::string& where) {
  std::map<int, std::map<int, Box>> by_id;  // id -> frame -> box
  for (const Detection& d : detections) {
    if (d.id < 0)
      throw InputError(where, fmt::format("frame {}: a detection without a track id (-1). These boxes need tracking "
                                          "first (SORT, as extraction does); prediction from detections takes boxes with track ids, "
                                          "e.g. MOT ground truth (gt.txt) or a tracker's output",
                                          d.frame));
    const auto [it, inserted] = by_id[d.id].emplace(d.frame, d.box);
    if (!inserted) throw InputError(where, fmt::format("frame {}: track {} has two boxes", d.frame, d.id));
  }
  std::vector<Track> tracks;
  for (const auto& [id, boxes] : by_id) {
    Track t;
    t.video = video.name;
    t.id = id;
    t.width = video.width;
    t.height = video.height;
    t.fps = video.fps;
    for (const auto& [f, b] : boxes) {
      t.frames.push_back(f);
      t.boxes.push_back(b);
    }
    tracks.push_back(std::move(t));
  }
  return tracks;
}

}  // namespace fvl

#include "fvl/plot/plot.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/freetype.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <variant>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/text.hpp"

// A figure is laid out once into a Scene, a list of shapes and texts in output pixels; the PNG
// back end rasterises the scene with OpenCV (2x supersampled, then area-downscaled, which
// anti-aliases thin lines and text alike), the SVG back end prints it. Text is measured with the
// raster font (DejaVu Sans through FreeType when present, else OpenCV's Hershey font), and the
// SVG asks for the same family, so both pictures have the same layout.

namespace fvl::plot {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------------------------
// Colours and style
// ---------------------------------------------------------------------------------------------

constexpr Color kBackground{255, 255, 255};
constexpr Color kInk{34, 34, 34};        // title, axis labels, spines
constexpr Color kTickInk{68, 68, 68};    // tick labels
constexpr Color kGrid{229, 229, 229};    // grid lines
constexpr Color kFrame{200, 200, 200};   // legend box, table rules
constexpr Color kHeaderFill{238, 241, 245};
constexpr Color kStripeFill{248, 249, 251};

// Okabe & Ito (2008), "Color Universal Design": distinguishable under the common colour-vision
// deficiencies. Yellow is last: it is faint on white.
constexpr Color kPalette[] = {
    {0, 114, 178},    // blue
    {213, 94, 0},     // vermillion
    {0, 158, 115},    // bluish green
    {230, 159, 0},    // orange
    {204, 121, 167},  // reddish purple
    {86, 180, 233},   // sky blue
    {0, 0, 0},        // black
    {240, 228, 66},   // yellow
};

/// Cap height of DejaVu Sans (and close for any sans-serif), as a fraction of the font size:
/// a text's visual centre sits this/2 above its baseline.
constexpr double kCapHeight = 0.73;

// ---------------------------------------------------------------------------------------------
// The scene
// ---------------------------------------------------------------------------------------------

enum class Anchor { Start, Middle, End };

struct RectItem {
  double x, y, w, h;
  std::optional<Color> fill, stroke;
  double stroke_width = 1;
};
struct PathItem {  // an open polyline
  std::vector<cv::Point2d> points;
  Color color;
  double width;
};
struct DotItem {  // a filled circle with an edge
  double x, y, radius;
  Color fill, edge;
  double edge_width;
};
struct TextItem {
  std::string text;  // valid UTF-8 without control characters
  double x, y;       // anchor point on the baseline; for vertical text, reading bottom to top
  double size;       // font size (em), pixels
  Anchor anchor = Anchor::Start;
  bool bold = false, vertical = false;
  Color color = kInk;
};
using Item = std::variant<RectItem, PathItem, DotItem, TextItem>;

struct Scene {
  int width = 0, height = 0;
  std::string title;  // for the SVG <title>
  std::vector<Item> items;
};

/// Valid UTF-8 with control characters replaced by spaces and invalid bytes by '?', so that
/// both the XML and the FreeType renderer accept any label.
std::string sanitize(std::string_view in) {
  std::string out;
  out.reserve(in.size());
  for (std::size_t i = 0; i < in.size();) {
    const auto c = static_cast<unsigned char>(in[i]);
    if (c < 0x80) {
      out += (c < 0x20 || c == 0x7f) ? ' ' : static_cast<char>(c);
      ++i;
      continue;
    }
    const int len = (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xe ? 3 : (c >> 3) == 0x1e ? 4 : 0;
    bool ok = len > 0 && i + len <= in.size();
    for (int k = 1; ok && k < len; ++k) ok = (static_cast<unsigned char>(in[i + k]) >> 6) == 0x2;
    if (ok) {
      out.append(in.substr(i, len));
      i += len;
    } else {
      out += '?';
      ++i;
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Fonts
// ---------------------------------------------------------------------------------------------

/// The raster font, one per thread (FreeType faces are not shared across threads).
class Typeface {
 public:
  static Typeface& instance() {
    thread_local Typeface face;
    return face;
  }

  /// Advance width of `text` at font size `size` (pixels).
  double width(const std::string& text, double size, bool bold) {
    if (text.empty()) return 0;
    // Measured at the supersampled size the PNG is drawn at, where hinting matters least.
    const int px = std::max(1, static_cast<int>(std::lround(size * 2)));
    if (auto& ft = bold && bold_ ? bold_ : regular_) {
      int baseline = 0;
      return ft->getTextSize(text, px, -1, &baseline).width / 2.0;
    }
    int baseline = 0;
    const std::string ascii = to_ascii(text);
    return cv::getTextSize(ascii, cv::FONT_HERSHEY_SIMPLEX, hershey_scale(px), bold ? 2 : 1, &baseline)
               .width / 2.0;
  }

  /// Draws `text` with its baseline starting at `origin` (pixels of `img`).
  void draw(cv::Mat& img, const std::string& text, cv::Point origin, int px, bool bold, const cv::Scalar& bgr) {
    if (text.empty()) return;
    if (auto& ft = bold && bold_ ? bold_ : regular_) {
      ft->putText(img, text, origin, px, bgr, -1, cv::LINE_AA, true);
      if (bold && !bold_) ft->putText(img, text, origin + cv::Point(1, 0), px, bgr, -1, cv::LINE_AA, true);
      return;
    }
    const int thickness = std::max(1, static_cast<int>(std::lround(px / (bold ? 9.0 : 14.0))));
    cv::putText(img, to_ascii(text), origin, cv::FONT_HERSHEY_SIMPLEX, hershey_scale(px), bgr, thickness,
                cv::LINE_AA);
  }

 private:
  Typeface() {
    regular_ = load({std::getenv("FVL_FONT"), "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                     "/usr/share/fonts/TTF/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf",
                     "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf"});
    if (regular_)
      bold_ = load({std::getenv("FVL_FONT_BOLD"), "/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf",
                    "/usr/share/fonts/TTF/DejaVuSans-Bold.ttf", "/usr/share/fonts/dejavu/DejaVuSans-Bold.ttf",
                    "/usr/share/fonts/truetype/liberation/LiberationSans-Bold.ttf"});
  }

  static cv::Ptr<cv::freetype::FreeType2> load(std::initializer_list<const char*> candidates) {
    for (const char* path : candidates) {
      if (!path || !*path) continue;
      std::error_code ec;
      if (!std::filesystem::is_regular_file(path, ec)) continue;
      try {
        auto ft = cv::freetype::createFreeType2();
        ft->loadFontData(path, 0);
        return ft;
      } catch (const cv::Exception&) {
        // not a font FreeType can read: try the next one
      }
    }
    return {};
  }

  // Hershey simplex capitals are 22 px high at scale 1.
  static double hershey_scale(int px) { return px * kCapHeight / 22.0; }
  static std::string to_ascii(const std::string& s) {
    std::string out;
    for (std::size_t i = 0; i < s.size(); ++i) {
      const auto c = static_cast<unsigned char>(s[i]);
      if (c < 0x80) {
        out += s[i];
      } else if ((c & 0xc0) == 0xc0) {
        out += '?';  // one per UTF-8 sequence
      }
    }
    return out;
  }

  cv::Ptr<cv::freetype::FreeType2> regular_, bold_;
};

double text_width(const std::string& text, double size, bool bold = false) {
  return Typeface::instance().width(text, size, bold);
}

/// A label that fits `max_width`: shrunk by up to a quarter, then cut (at a UTF-8 character
/// boundary) and ended with "...". Updates `size`.
std::string fit_text(const std::string& text, double& size, bool bold, double max_width) {
  if (text.empty() || max_width <= 0) return text;
  const double w = text_width(text, size, bold);
  if (w <= max_width) return text;
  const double shrunk = std::max(size * 0.75, size * max_width / w);
  size = shrunk;
  if (text_width(text, size, bold) <= max_width) return text;
  std::vector<std::size_t> starts;  // byte offsets of the characters
  for (std::size_t i = 0; i < text.size(); ++i)
    if ((static_cast<unsigned char>(text[i]) & 0xc0) != 0x80) starts.push_back(i);
  auto prefix = [&](std::size_t k) { return text.substr(0, k < starts.size() ? starts[k] : text.size()) + "..."; };
  std::size_t lo = 0, hi = starts.size();  // the most characters that fit
  while (lo < hi) {
    const std::size_t mid = (lo + hi + 1) / 2;
    if (text_width(prefix(mid), size, bold) <= max_width) lo = mid;
    else hi = mid - 1;
  }
  return prefix(lo);
}

// ---------------------------------------------------------------------------------------------
// PNG back end
// ---------------------------------------------------------------------------------------------

cv::Scalar bgr(const Color& c) { return {double(c[2]), double(c[1]), double(c[0])}; }

constexpr int kShift = 4;  // OpenCV fixed-point bits for sub-pixel geometry
constexpr double kFix = 1 << kShift;

class Rasterizer {
 public:
  Rasterizer(const Scene& scene) : scene_(scene) {
    // 2x supersampling, unless the picture is huge.
    k_ = double(scene.width) * scene.height <= 6e6 ? 2.0 : 1.0;
    img_ = cv::Mat(static_cast<int>(std::lround(scene.height * k_)), static_cast<int>(std::lround(scene.width * k_)),
                   CV_8UC3, bgr(kBackground));
  }

  cv::Mat run() {
    for (const Item& item : scene_.items) std::visit([this](const auto& it) { draw(it); }, item);
    if (k_ == 1.0) return img_;
    cv::Mat out;
    cv::resize(img_, out, cv::Size(scene_.width, scene_.height), 0, 0, cv::INTER_AREA);
    return out;
  }

 private:
  cv::Point fix(double x, double y) const {
    return {static_cast<int>(std::lround(x * k_ * kFix)), static_cast<int>(std::lround(y * k_ * kFix))};
  }
  int thick(double w) const { return std::max(1, static_cast<int>(std::lround(w * k_))); }

  void draw(const RectItem& r) {
    if (r.w <= 0 || r.h <= 0) return;
    if (r.fill) {
      // Crisp edges: filled rectangles snap to the supersampled grid.
      const cv::Point a(static_cast<int>(std::lround(r.x * k_)), static_cast<int>(std::lround(r.y * k_)));
      const cv::Point b(static_cast<int>(std::lround((r.x + r.w) * k_)) - 1,
                        static_cast<int>(std::lround((r.y + r.h) * k_)) - 1);
      if (b.x >= a.x && b.y >= a.y) cv::rectangle(img_, a, b, bgr(*r.fill), cv::FILLED, cv::LINE_8);
    }
    if (r.stroke) {
      cv::rectangle(img_, fix(r.x, r.y), fix(r.x + r.w, r.y + r.h), bgr(*r.stroke), thick(r.stroke_width),
                    cv::LINE_AA, kShift);
    }
  }

  void draw(const PathItem& p) {
    if (p.points.size() < 2) return;
    std::vector<cv::Point> pts;
    pts.reserve(p.points.size());
    for (const auto& q : p.points) pts.push_back(fix(q.x, q.y));
    cv::polylines(img_, pts, false, bgr(p.color), thick(p.width), cv::LINE_AA, kShift);
  }

  void draw(const DotItem& d) {
    const cv::Point c = fix(d.x, d.y);
    cv::circle(img_, c, static_cast<int>(std::lround((d.radius + d.edge_width / 2) * k_ * kFix)), bgr(d.edge),
               cv::FILLED, cv::LINE_AA, kShift);
    cv::circle(img_, c, static_cast<int>(std::lround((d.radius - d.edge_width / 2) * k_ * kFix)), bgr(d.fill),
               cv::FILLED, cv::LINE_AA, kShift);
  }

  void draw(const TextItem& t) {
    if (t.text.empty()) return;
    Typeface& face = Typeface::instance();
    const int px = std::max(1, static_cast<int>(std::lround(t.size * k_)));
    const double w = face.width(t.text, t.size, t.bold) * k_;
    const double shift = t.anchor == Anchor::Start ? 0 : t.anchor == Anchor::Middle ? w / 2 : w;
    if (!t.vertical) {
      face.draw(img_, t.text, {static_cast<int>(std::lround(t.x * k_ - shift)), static_cast<int>(std::lround(t.y * k_))},
                px, t.bold, bgr(t.color));
      return;
    }
    // Vertical text: draw it horizontally on a strip of background, turn the strip a quarter
    // counter-clockwise and darken the picture with it (text is dark on the light background).
    const int ascent = static_cast<int>(std::ceil(px * 1.0)), descent = static_cast<int>(std::ceil(px * 0.3));
    const int pad = 2, sw = static_cast<int>(std::ceil(w)) + 2 * pad;
    cv::Mat strip(ascent + descent, sw, CV_8UC3, bgr(kBackground));
    face.draw(strip, t.text, {pad, ascent}, px, t.bold, bgr(t.color));
    cv::Mat turned;
    cv::rotate(strip, turned, cv::ROTATE_90_COUNTERCLOCKWISE);
    // The strip's baseline row becomes column `ascent`; its start (left) goes to the bottom.
    const int left = static_cast<int>(std::lround(t.x * k_)) - ascent;
    const int top = static_cast<int>(std::lround(t.y * k_ + shift)) - (sw - pad);
    const cv::Rect dst = cv::Rect(left, top, turned.cols, turned.rows) & cv::Rect(0, 0, img_.cols, img_.rows);
    if (dst.empty()) return;
    cv::Mat region = img_(dst);
    cv::min(region, turned(cv::Rect(dst.x - left, dst.y - top, dst.width, dst.height)), region);
  }

  const Scene& scene_;
  double k_ = 2;
  cv::Mat img_;
};

std::string encode_png(const Scene& scene, const std::filesystem::path& path) {
  const cv::Mat img = Rasterizer(scene).run();
  std::vector<unsigned char> bytes;
  if (!cv::imencode(".png", img, bytes)) throw InputError(path.string(), "PNG encoding failed");
  return {bytes.begin(), bytes.end()};
}

// ---------------------------------------------------------------------------------------------
// SVG back end
// ---------------------------------------------------------------------------------------------

std::string xml_escape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string hex(const Color& c) { return fmt::format("#{:02x}{:02x}{:02x}", c[0], c[1], c[2]); }

/// Coordinates with two decimals: finer than any screen, and what tests match against.
std::string num(double v) { return fmt::format("{:.2f}", v); }

std::string encode_svg(const Scene& scene) {
  std::string out;
  out += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  out += fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" "
      "font-family=\"'DejaVu Sans', Verdana, 'Helvetica Neue', Arial, sans-serif\">\n",
      scene.width, scene.height);
  if (!scene.title.empty()) out += fmt::format("<title>{}</title>\n", xml_escape(scene.title));
  out += fmt::format("<rect x=\"0\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"{}\"/>\n", scene.width, scene.height,
                     hex(kBackground));
  for (const Item& item : scene.items) {
    if (const auto* r = std::get_if<RectItem>(&item)) {
      if (r->w <= 0 || r->h <= 0) continue;
      out += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{}\"", num(r->x), num(r->y),
                         num(r->w), num(r->h), r->fill ? hex(*r->fill) : "none");
      if (r->stroke) out += fmt::format(" stroke=\"{}\" stroke-width=\"{}\"", hex(*r->stroke), num(r->stroke_width));
      out += "/>\n";
    } else if (const auto* p = std::get_if<PathItem>(&item)) {
      if (p->points.size() < 2) continue;
      out += "<polyline points=\"";
      for (std::size_t i = 0; i < p->points.size(); ++i) {
        if (i) out += ' ';
        out += fmt::format("{:.2f},{:.2f}", p->points[i].x, p->points[i].y);
      }
      out += fmt::format(
          "\" fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" stroke-linejoin=\"round\" stroke-linecap=\"round\"/>\n",
          hex(p->color), num(p->width));
    } else if (const auto* d = std::get_if<DotItem>(&item)) {
      out += fmt::format("<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\" stroke=\"{}\" stroke-width=\"{}\"/>\n",
                         num(d->x), num(d->y), num(d->radius), hex(d->fill), hex(d->edge), num(d->edge_width));
    } else if (const auto* t = std::get_if<TextItem>(&item)) {
      if (t->text.empty()) continue;
      const char* anchor = t->anchor == Anchor::Start ? "start" : t->anchor == Anchor::Middle ? "middle" : "end";
      out += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"{}\" text-anchor=\"{}\" fill=\"{}\"", num(t->x),
                         num(t->y), num(t->size), anchor, hex(t->color));
      if (t->bold) out += " font-weight=\"bold\"";
      if (t->vertical) out += fmt::format(" transform=\"rotate(-90 {} {})\"", num(t->x), num(t->y));
      out += fmt::format(">{}</text>\n", xml_escape(t->text));
    }
  }
  out += "</svg>\n";
  return out;
}

// ---------------------------------------------------------------------------------------------
// Output
// ---------------------------------------------------------------------------------------------

enum class Format { Png, Svg };

Format format_of(const std::filesystem::path& path) {
  const std::string ext = lowercase(path.extension().string());
  if (ext == ".png") return Format::Png;
  if (ext == ".svg") return Format::Svg;
  throw InputError(path.string(), ext.empty() ? "no picture format: name the file .png or .svg"
                                              : "unknown picture format \"" + ext + "\": use .png or .svg");
}

void write_scene(const Scene& scene, const std::filesystem::path& path) {
  const Format f = format_of(path);  // before any work, so a bad name fails fast
  write_file_atomic(path, f == Format::Png ? encode_png(scene, path) : encode_svg(scene));
}

// ---------------------------------------------------------------------------------------------
// Ticks
// ---------------------------------------------------------------------------------------------

std::string format_tick(double v, double step) {
  if (v == 0 || std::abs(v) < std::abs(step) * 1e-9) return "0";
  const double a = std::abs(v);
  const int step_exp = static_cast<int>(std::floor(std::log10(std::abs(step)) + 1e-9));
  if (a >= 1e6 || a < 1e-4) {
    // Scientific with the digits the step needs, trailing zeros dropped: 2.5e6, 3e-5, -1e300.
    int e = static_cast<int>(std::floor(std::log10(a) + 1e-12));
    const int digits = std::clamp(e - step_exp, 0, 15);
    std::string ms = fmt::format("{:.{}f}", v / std::pow(10.0, e), digits);
    if (std::abs(std::strtod(ms.c_str(), nullptr)) >= 10) {
      ++e;  // the mantissa rounded up to 10
      ms = fmt::format("{:.{}f}", v / std::pow(10.0, e), digits);
    }
    if (ms.find('.') != std::string::npos) {
      ms.erase(ms.find_last_not_of('0') + 1);
      if (ms.back() == '.') ms.pop_back();
    }
    return ms + "e" + std::to_string(e);
  }
  return fmt::format("{:.{}f}", v, std::max(0, -step_exp));
}

/// Ticks for a log10 axis spanning [10^llo, 10^lhi]: decades (every 1, 2, 5, ... decades) when
/// three or more fall inside; else 1-2-5 (or 1-5) mantissas when they fit; else two decades; else
/// (less than a factor of ten) linear nice ticks.
Ticks log_ticks(double llo, double lhi, int max_ticks) {
  const int d0 = static_cast<int>(std::ceil(llo - 1e-9)), d1 = static_cast<int>(std::floor(lhi + 1e-9));
  Ticks decades;
  for (int every : {1, 2, 5, 10, 20, 50, 100, 200}) {
    decades = {};
    decades.step = every;
    for (int d = d0; d <= d1; ++d) {
      if (((d % every) + every) % every != 0) continue;
      const double v = std::pow(10.0, d);
      decades.values.push_back(v);
      decades.labels.push_back(format_tick(v, v));
    }
    if (static_cast<int>(decades.values.size()) <= max_ticks) break;
  }
  if (decades.values.size() >= 3) return decades;
  for (const auto& mantissas : {std::vector<double>{1, 2, 5}, std::vector<double>{1, 5}}) {
    Ticks t;
    for (int d = d0 - 1; d <= d1; ++d) {
      for (double m : mantissas) {
        const double v = m * std::pow(10.0, d);
        const double lv = std::log10(v);
        if (lv < llo - 1e-9 || lv > lhi + 1e-9) continue;
        t.values.push_back(v);
        t.labels.push_back(format_tick(v, std::pow(10.0, d)));
      }
    }
    if (t.values.size() >= 2 && static_cast<int>(t.values.size()) <= max_ticks) return t;
  }
  if (decades.values.size() >= 2) return decades;
  return nice_ticks(std::pow(10.0, llo), std::pow(10.0, lhi), max_ticks);
}

// ---------------------------------------------------------------------------------------------
// Figure layout
// ---------------------------------------------------------------------------------------------

struct FigureSpec {
  const std::string& title;
  const std::string& xlabel;
  const std::string& ylabel;
  const std::vector<Figure::Series>& series;
  bool log_y;
  int width, height;
};

/// Sizes in output pixels, scaled with the figure (the defaults suit 900 x 560).
struct Style {
  double s;
  double title, label, tick, legend;  // font sizes
  double pad, gap, tick_len, line_width, marker, grid;
  explicit Style(int w, int h)
      : s(std::clamp(std::min(w / 900.0, h / 560.0), 0.6, 4.0)),
        title(19 * s), label(15 * s), tick(13 * s), legend(13.5 * s),
        pad(16 * s), gap(9 * s), tick_len(5 * s), line_width(2.2 * s), marker(3.6 * s), grid(1 * s) {}
};

/// A line point is drawn when both coordinates are finite (and y positive on a log axis).
bool drawable(double x, double y, bool log_y) { return std::isfinite(x) && std::isfinite(y) && (!log_y || y > 0); }

struct Range {
  double lo = std::numeric_limits<double>::infinity(), hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  bool empty() const { return !(lo <= hi); }
};

/// Widens a degenerate range so that an axis can be drawn: a constant value v shows as v +- 10%.
void widen(double& lo, double& hi, double zero_half_width) {
  if (hi > lo) return;
  const double v = lo;
  const double half = v == 0 ? zero_half_width : std::abs(v) * 0.1;
  lo = v - half;
  hi = v + half;
}

/// Keeps a range finite and of finite span (for data near the limits of double).
void keep_finite(double& lo, double& hi) {
  constexpr double kMax = 1e300;
  lo = std::clamp(lo, -kMax, kMax);
  hi = std::clamp(hi, -kMax, kMax);
  if (!(hi > lo)) hi = lo + 1;
}

struct Layout {
  PlotArea area;
  Scene scene;
};

/// The data ranges a figure's axes span: line points padded by a margin, bars exactly, the zero
/// line of linear bars included.
void data_ranges(const FigureSpec& f, PlotArea& a) {
  Range xr, yr, bar_x;  // y in log10 units on a log axis
  bool bars = false;
  for (const auto& s : f.series) {
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (s.bars) {
        bars = true;
        bar_x.add(s.x[i]);
        bar_x.add(s.x[i] + s.bin_width);
        if (!f.log_y) yr.add(s.y[i]);
        else if (s.y[i] > 0) yr.add(std::log10(s.y[i]));
      } else if (drawable(s.x[i], s.y[i], f.log_y)) {
        xr.add(s.x[i]);
        yr.add(f.log_y ? std::log10(s.y[i]) : s.y[i]);
      }
    }
  }

  // x: lines get a 2% margin so that their end points and markers stay off the frame.
  double xlo = 0, xhi = 1;
  if (!xr.empty()) {
    xlo = xr.lo;
    xhi = xr.hi;
    widen(xlo, xhi, 1);
    const double m = 0.02 * (xhi - xlo);
    xlo -= m;
    xhi += m;
  }
  if (!bar_x.empty()) {
    xlo = xr.empty() ? bar_x.lo : std::min(xlo, bar_x.lo);
    xhi = xr.empty() ? bar_x.hi : std::max(xhi, bar_x.hi);
  }
  keep_finite(xlo, xhi);

  // y: a 5% margin; linear bars start at zero.
  double ylo, yhi;
  if (yr.empty()) {
    ylo = 0;
    yhi = 1;
  } else {
    ylo = yr.lo;
    yhi = yr.hi;
    if (bars && f.log_y) ylo = std::min(ylo, 0.0);  // log bars rise from a count of 1
    if (f.log_y && !(yhi > ylo)) {  // a constant on a log axis: half a decade either side
      ylo -= 0.5;
      yhi += 0.5;
    }
    widen(ylo, yhi, 1);
    const double m = 0.05 * (yhi - ylo);
    const bool from_zero = bars && !f.log_y && ylo >= 0;
    ylo = from_zero ? 0 : ylo - m;
    yhi += m;
    if (bars && !f.log_y && yhi <= 0) yhi = 1;
  }
  if (f.log_y) {
    keep_finite(ylo, yhi);
    ylo = std::clamp(ylo, -300.0, 300.0);
    yhi = std::clamp(yhi, ylo + 1e-6, 300.0);
    a.y_min = std::pow(10.0, ylo);
    a.y_max = std::pow(10.0, yhi);
  } else {
    keep_finite(ylo, yhi);
    a.y_min = ylo;
    a.y_max = yhi;
  }
  a.x_min = xlo;
  a.x_max = xhi;
  a.log_y = f.log_y;
}

/// Runs of consecutive drawable points: NaN (or a non-positive y on a log axis) breaks a line.
std::vector<std::vector<cv::Point2d>> runs_of(const Figure::Series& s, const PlotArea& a) {
  std::vector<std::vector<cv::Point2d>> runs(1);
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    if (!drawable(s.x[i], s.y[i], a.log_y)) {
      if (!runs.back().empty()) runs.emplace_back();
      continue;
    }
    runs.back().emplace_back(a.px(s.x[i]), a.py(s.y[i]));
  }
  if (runs.back().empty()) runs.pop_back();
  return runs;
}

/// The pieces of a polyline that a dash pattern strokes: (on, off) lengths in output pixels,
/// walked along the arc length, so a dash turns corners. Solid: the polyline itself.
std::vector<std::vector<cv::Point2d>> dash_pieces(const std::vector<cv::Point2d>& run, Dash dash, const Style& st) {
  if (dash == Dash::Solid || run.size() < 2) return {run};
  // The round ends of the stroke lengthen each dash by its width, so gaps are longer than they look.
  const double on = (dash == Dash::Dashed ? 6.5 : 0.6) * st.s, off = (dash == Dash::Dashed ? 5.5 : 3.9) * st.s;
  std::vector<std::vector<cv::Point2d>> pieces;
  bool drawing = true;
  double left = on;  // of the current dash or gap
  pieces.push_back({run[0]});
  for (std::size_t i = 1; i < run.size(); ++i) {
    cv::Point2d p = run[i - 1];
    const cv::Point2d q = run[i];
    double seg = std::hypot(q.x - p.x, q.y - p.y);
    while (seg > left) {
      p += (q - p) * (left / seg);
      seg -= left;
      if (drawing) pieces.back().push_back(p);
      else pieces.push_back({p});
      drawing = !drawing;
      left = drawing ? on : off;
    }
    left -= seg;
    if (drawing) pieces.back().push_back(q);
  }
  if (drawing && pieces.back().size() < 2) pieces.pop_back();  // a dash that began at the very end
  return pieces;
}

struct BarRect {
  double x, y, w, h;
};

/// The rectangles of every bar series; several histograms share each bin side by side.
std::vector<std::vector<BarRect>> bar_rects(const FigureSpec& f, const PlotArea& a) {
  int nbars = 0;
  for (const auto& s : f.series) nbars += s.bars;
  std::vector<std::vector<BarRect>> out;
  int j = 0;
  const double base = a.log_y ? a.y_min : std::clamp(0.0, a.y_min, a.y_max);
  for (const auto& s : f.series) {
    out.emplace_back();
    if (!s.bars) continue;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!(s.y[i] > 0)) continue;
      double x0 = s.x[i], x1 = s.x[i] + s.bin_width;
      if (nbars > 1) {
        const double sub = s.bin_width * 0.84 / nbars;
        x0 = s.x[i] + s.bin_width * 0.08 + j * sub;
        x1 = x0 + sub;
      }
      const double top = a.py(s.y[i]), bottom = a.py(base);
      out.back().push_back({a.px(x0), top, a.px(x1) - a.px(x0), bottom - top});
    }
    ++j;
  }
  return out;
}

struct Legend {
  double w = 0, h = 0, row, sample, text_size;
  std::vector<std::size_t> entries;  // series indices
  std::vector<std::string> texts;    // their labels, cut to at most 40% of the figure's width
};

Legend measure_legend(const FigureSpec& f, const Style& st) {
  Legend L;
  L.row = st.legend * 1.55;
  L.sample = 28 * st.s;
  L.text_size = st.legend;
  double text = 0;
  for (std::size_t i = 0; i < f.series.size(); ++i) {
    if (f.series[i].label.empty()) continue;
    L.entries.push_back(i);
    double size = st.legend;
    L.texts.push_back(fit_text(sanitize(f.series[i].label), size, false, std::max(80.0, 0.4 * f.width)));
    L.text_size = std::min(L.text_size, size);
  }
  for (const auto& t : L.texts) text = std::max(text, text_width(t, L.text_size));
  if (L.entries.empty()) return L;
  L.w = st.gap * 2 + L.sample + st.gap + text;
  L.h = st.gap * 1.4 + L.row * L.entries.size();
  return L;
}

/// How much data a legend box at (x, y) would hide: line samples every ~2 px and marker points
/// inside it, plus bar area (in units of 4 px^2).
double legend_overlap(const FigureSpec& f, const PlotArea& a, const std::vector<std::vector<BarRect>>& bars,
                      double x, double y, double w, double h, double margin) {
  const double x0 = x - margin, y0 = y - margin, x1 = x + w + margin, y1 = y + h + margin;
  auto inside = [&](double px, double py) { return px >= x0 && px <= x1 && py >= y0 && py <= y1; };
  double score = 0;
  for (std::size_t si = 0; si < f.series.size(); ++si) {
    const auto& s = f.series[si];
    if (s.bars) {
      for (const auto& b : bars[si]) {
        const double ox = std::min(x1, b.x + b.w) - std::max(x0, b.x);
        const double oy = std::min(y1, b.y + b.h) - std::max(y0, b.y);
        if (ox > 0 && oy > 0) score += ox * oy / 4;
      }
      continue;
    }
    for (const auto& run : runs_of(s, a)) {
      if (run.size() == 1 && inside(run[0].x, run[0].y)) score += 1;
      for (std::size_t i = 1; i < run.size(); ++i) {
        const double len = std::hypot(run[i].x - run[i - 1].x, run[i].y - run[i - 1].y);
        const int n = std::min(2000, static_cast<int>(len / 2) + 1);
        for (int k = 0; k <= n; ++k) {
          const double t = double(k) / n;
          if (inside(run[i - 1].x + t * (run[i].x - run[i - 1].x), run[i - 1].y + t * (run[i].y - run[i - 1].y)))
            score += 1;
        }
      }
    }
  }
  return score;
}

Ticks y_ticks(const PlotArea& a, const Style& st, double plot_h) {
  const int max_ticks = std::clamp(static_cast<int>(plot_h / (st.tick * 3.4)), 2, 10);
  return a.log_y ? log_ticks(std::log10(a.y_min), std::log10(a.y_max), max_ticks)
                 : nice_ticks(a.y_min, a.y_max, max_ticks);
}

/// x ticks as dense as their labels allow (each label gets its width plus a gap).
Ticks x_ticks(const PlotArea& a, const Style& st, double plot_w) {
  int max_ticks = std::clamp(static_cast<int>(plot_w / (st.tick * 4)), 2, 12);
  Ticks t;
  for (;; --max_ticks) {
    t = nice_ticks(a.x_min, a.x_max, max_ticks);
    double widest = 0;
    for (const auto& l : t.labels) widest = std::max(widest, text_width(l, st.tick));
    if (max_ticks <= 2 || (widest + 2.5 * st.gap) * t.values.size() <= plot_w) break;
  }
  return t;
}

/// Where the legend goes: inside, in the corner where it hides the least data; outside on the
/// right (narrowing the axes, `a`) when every corner would hide some and the figure is wide enough.
std::pair<double, double> place_legend(const FigureSpec& f, const Style& st, const Legend& L, PlotArea& a) {
  double lx = 0, ly = 0;
  const auto bars = bar_rects(f, a);
  const double inset = st.gap;
  struct Corner {
    double x, y;
  };
  const Corner corners[] = {
      {a.left + a.width - inset - L.w, a.top + inset},             // top right
      {a.left + inset, a.top + inset},                             // top left
      {a.left + a.width - inset - L.w, a.top + a.height - inset - L.h},  // bottom right
      {a.left + inset, a.top + a.height - inset - L.h},            // bottom left
  };
  double best = std::numeric_limits<double>::infinity();
  for (const auto& c : corners) {
    const double score = legend_overlap(f, a, bars, c.x, c.y, L.w, L.h, st.marker + 2 * st.s);
    if (score < best) {
      best = score;
      lx = c.x;
      ly = c.y;
    }
  }
  const bool fits_inside = L.w < a.width - 2 * inset && L.h < a.height - 2 * inset;
  const double outside_w = a.width - L.w - 1.5 * st.gap;
  if ((best > 0 || !fits_inside) && outside_w >= 0.55 * f.width) {
    const double right = st.pad + L.w + 1.5 * st.gap;
    a.width = f.width - a.left - right;
    lx = a.left + a.width + 1.5 * st.gap;
    ly = a.top;
  }
  return {lx, ly};
}

/// Grid lines under the data, at the ticks (horizontal only under bars, which they would cut).
void draw_grid(const FigureSpec& f, const Style& st, const PlotArea& a, const Ticks& xt, const Ticks& yt,
               std::vector<Item>& items) {
  const double x_end = a.left + a.width, y_end = a.top + a.height;
  for (double v : yt.values) {
    const double y = a.py(v);
    if (y < a.top - 0.5 || y > y_end + 0.5) continue;
    items.push_back(PathItem{{{a.left, y}, {x_end, y}}, kGrid, st.grid});
  }
  const bool any_bars = std::any_of(f.series.begin(), f.series.end(), [](const auto& s) { return s.bars; });
  for (double v : xt.values) {
    const double x = a.px(v);
    if (any_bars || x < a.left - 0.5 || x > x_end + 0.5) continue;
    items.push_back(PathItem{{{x, a.top}, {x, y_end}}, kGrid, st.grid});
  }
}

/// The data: bars, then lines over them, markers on top.
void draw_data(const FigureSpec& f, const Style& st, const PlotArea& a, std::vector<Item>& items) {
  const auto bars = bar_rects(f, a);
  for (std::size_t si = 0; si < f.series.size(); ++si) {
    const auto& s = f.series[si];
    if (!s.bars) continue;
    for (const auto& b : bars[si]) {
      // A hairline of background separates neighbouring bars when they are wide enough.
      const bool edge = b.w > 6 * st.s;
      items.push_back(RectItem{b.x, b.y, b.w, b.h, s.color, edge ? std::optional<Color>(kBackground) : std::nullopt,
                               0.8 * st.s});
    }
  }
  for (const auto& s : f.series) {
    if (s.bars) continue;
    for (const auto& run : runs_of(s, a)) {
      if (run.size() < 2) continue;
      for (auto& piece : dash_pieces(run, s.dash, st)) items.push_back(PathItem{std::move(piece), s.color, st.line_width});
    }
  }
  for (const auto& s : f.series) {
    if (s.bars) continue;
    for (const auto& run : runs_of(s, a)) {
      // A lone point between breaks would be invisible as a line: it always gets a marker.
      if (!s.markers && run.size() != 1) continue;
      for (const auto& p : run) items.push_back(DotItem{p.x, p.y, st.marker, s.color, kBackground, 1.2 * st.s});
    }
  }
}

/// The left and bottom spines, outward ticks and their labels (and minor ticks on a log axis).
void draw_axes(const Style& st, const PlotArea& a, const Ticks& xt, const Ticks& yt, std::vector<Item>& items) {
  const double x_end = a.left + a.width, y_end = a.top + a.height;
  items.push_back(PathItem{{{a.left, a.top}, {a.left, y_end}, {x_end, y_end}}, kInk, 1.1 * st.s});
  for (std::size_t i = 0; i < yt.values.size(); ++i) {
    const double y = a.py(yt.values[i]);
    if (y < a.top - 0.5 || y > y_end + 0.5) continue;
    items.push_back(PathItem{{{a.left - st.tick_len, y}, {a.left, y}}, kInk, 1.1 * st.s});
    items.push_back(TextItem{yt.labels[i], a.left - st.tick_len - st.gap * 0.6, y + st.tick * kCapHeight / 2, st.tick,
                             Anchor::End, false, false, kTickInk});
  }
  if (a.log_y) {  // unlabelled minor ticks at 2..9 x 10^k
    const int d0 = static_cast<int>(std::floor(std::log10(a.y_min))), d1 = static_cast<int>(std::ceil(std::log10(a.y_max)));
    if (d1 - d0 <= 12) {
      for (int d = d0; d <= d1; ++d) {
        for (int m = 2; m <= 9; ++m) {
          const double y = a.py(m * std::pow(10.0, d));
          if (y < a.top || y > y_end) continue;
          items.push_back(PathItem{{{a.left - st.tick_len * 0.55, y}, {a.left, y}}, kInk, 0.8 * st.s});
        }
      }
    }
  }
  for (std::size_t i = 0; i < xt.values.size(); ++i) {
    const double x = a.px(xt.values[i]);
    if (x < a.left - 0.5 || x > x_end + 0.5) continue;
    items.push_back(PathItem{{{x, y_end}, {x, y_end + st.tick_len}}, kInk, 1.1 * st.s});
    items.push_back(TextItem{xt.labels[i], x, y_end + st.tick_len + st.gap * 0.5 + st.tick * kCapHeight + st.s, st.tick,
                             Anchor::Middle, false, false, kTickInk});
  }
}

/// The legend box at (lx, ly): a sample of each series (its dash and marker, or a bar swatch) and
/// its label.
void draw_legend(const FigureSpec& f, const Style& st, const Legend& L, double lx, double ly, std::vector<Item>& items) {
  items.push_back(RectItem{lx, ly, L.w, L.h, kBackground, kFrame, 1.0 * st.s});
  for (std::size_t k = 0; k < L.entries.size(); ++k) {
    const auto& s = f.series[L.entries[k]];
    const double cy = ly + st.gap * 0.7 + L.row * (k + 0.5);
    const double sx = lx + st.gap;
    if (s.bars) {
      const double side = st.legend * 0.85;
      items.push_back(RectItem{sx + (L.sample - side) / 2, cy - side / 2, side, side, s.color, std::nullopt, 0});
    } else {
      for (auto& piece : dash_pieces({{sx, cy}, {sx + L.sample, cy}}, s.dash, st))
        items.push_back(PathItem{std::move(piece), s.color, st.line_width});
      if (s.markers) items.push_back(DotItem{sx + L.sample / 2, cy, st.marker, s.color, kBackground, 1.2 * st.s});
    }
    items.push_back(TextItem{L.texts[k], sx + L.sample + st.gap, cy + L.text_size * kCapHeight / 2, L.text_size,
                             Anchor::Start});
  }
}

Layout layout_figure(const FigureSpec& f) {
  const Style st(f.width, f.height);
  Layout out;
  PlotArea& a = out.area;
  data_ranges(f, a);
  // Labels too long for the figure shrink a little, then are cut with "...".
  double title_size = st.title, xlabel_size = st.label, ylabel_size = st.label;
  const std::string title = fit_text(sanitize(f.title), title_size, true, f.width - 2 * st.pad);
  const std::string xlabel = fit_text(sanitize(f.xlabel), xlabel_size, false, f.width - 2 * st.pad);
  std::string ylabel = sanitize(f.ylabel);

  // Vertical margins, then the y ticks (their labels' width sets the left margin).
  const double top = st.pad + (title.empty() ? 0.5 * st.tick : title_size * 1.25 + st.gap);
  const double bottom = st.pad + (xlabel.empty() ? 0 : st.label * 1.2 + st.gap) + st.tick * 1.15 + st.tick_len + st.gap;
  a.top = top;
  a.height = std::max(10.0, f.height - top - bottom);
  const Ticks yt = y_ticks(a, st, a.height);
  double ylab_w = 0;
  for (const auto& l : yt.labels) ylab_w = std::max(ylab_w, text_width(l, st.tick));
  a.left = st.pad + (ylabel.empty() ? 0 : st.label * 1.2 + st.gap) + ylab_w + st.tick_len + st.gap * 0.8;
  const double right = st.pad + st.tick;  // room for the last x tick label's overhang
  a.width = std::max(10.0, f.width - a.left - right);
  ylabel = fit_text(ylabel, ylabel_size, false, a.height + bottom * 0.5);

  const Legend L = measure_legend(f, st);
  const auto [lx, ly] = L.entries.empty() ? std::pair<double, double>{0, 0} : place_legend(f, st, L, a);
  const Ticks xt = x_ticks(a, st, a.width);

  Scene& sc = out.scene;
  sc.width = f.width;
  sc.height = f.height;
  sc.title = title;
  auto& items = sc.items;
  draw_grid(f, st, a, xt, yt, items);
  draw_data(f, st, a, items);
  draw_axes(st, a, xt, yt, items);
  if (!xlabel.empty())
    items.push_back(TextItem{xlabel, std::clamp(a.left + a.width / 2, st.pad + text_width(xlabel, xlabel_size) / 2,
                                                f.width - st.pad - text_width(xlabel, xlabel_size) / 2),
                             f.height - st.pad - st.label * 0.2, xlabel_size, Anchor::Middle});
  if (!ylabel.empty())
    items.push_back(TextItem{ylabel, st.pad + st.label * 0.95, a.top + a.height / 2, ylabel_size, Anchor::Middle, false,
                             true});
  if (!title.empty()) {
    // Centred over the axes when it fits there, else over the figure.
    double tx = a.left + a.width / 2;
    const double tw = text_width(title, title_size, true);
    if (tx - tw / 2 < st.pad || tx + tw / 2 > f.width - st.pad) tx = f.width / 2.0;
    items.push_back(TextItem{title, tx, st.pad + title_size * 0.85, title_size, Anchor::Middle, true});
  }
  if (!L.entries.empty()) draw_legend(f, st, L, lx, ly, items);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Table layout
// ---------------------------------------------------------------------------------------------

/// Looks like a number (12, -0.5, 1e-3, 45.2%, 3.1x): right-aligned so digits line up.
bool numeric_cell(const std::string& s) {
  if (s.empty()) return false;
  const char* b = s.c_str();
  char* e = nullptr;
  std::strtod(b, &e);
  if (e == b) return false;
  const std::string rest(e);
  return rest.empty() || rest == "%" || rest == "x" || rest == " %";
}
bool blank_cell(const std::string& s) { return s.empty() || s == "-" || s == "n/a" || s == "\xe2\x80\x94"; }

Scene layout_table(const std::string& title_in, const std::vector<std::string>& header_in,
                   const std::vector<std::vector<std::string>>& rows_in) {
  const double size = 15, title_size = 17, pad_x = 15, row_h = 32, margin = 18;
  const std::string title = sanitize(title_in);
  std::vector<std::string> header;
  for (const auto& h : header_in) header.push_back(sanitize(h));
  std::vector<std::vector<std::string>> rows;
  std::size_t ncols = header.size();
  for (const auto& r : rows_in) {
    rows.emplace_back();
    for (const auto& c : r) rows.back().push_back(sanitize(c));
    ncols = std::max(ncols, r.size());
  }
  header.resize(ncols);
  for (auto& r : rows) r.resize(ncols);

  std::vector<double> col_w(ncols, 0);
  std::vector<bool> numeric(ncols, false);
  for (std::size_t c = 0; c < ncols; ++c) {
    col_w[c] = text_width(header[c], size, true);
    bool any = false, all = true;
    for (const auto& r : rows) {
      col_w[c] = std::max(col_w[c], text_width(r[c], size));
      if (blank_cell(r[c])) continue;
      const bool n = numeric_cell(r[c]);
      any |= n;
      all &= n;
    }
    numeric[c] = any && all;
    col_w[c] += 2 * pad_x;
  }
  double table_w = 0;
  for (double w : col_w) table_w += w;
  const double title_w = text_width(title, title_size, true);
  const bool has_header = std::any_of(header.begin(), header.end(), [](const auto& h) { return !h.empty(); });
  const bool empty = ncols == 0 || (rows.empty() && !has_header);
  if (empty) table_w = std::max(table_w, text_width("(empty table)", size) + 2 * pad_x);

  Scene sc;
  sc.title = title;
  sc.width = static_cast<int>(std::ceil(std::max({table_w, title_w, 160.0}) + 2 * margin));
  const double title_h = title.empty() ? 0 : title_size * 1.9;
  const double n_rows = (has_header ? 1 : 0) + std::max<std::size_t>(rows.size(), empty ? 1 : 0);
  sc.height = static_cast<int>(std::ceil(margin * 2 + title_h + row_h * n_rows));
  auto& items = sc.items;
  const double x0 = margin;
  double y = margin;
  if (!title.empty()) {
    items.push_back(TextItem{title, x0, y + title_size, title_size, Anchor::Start, true});
    y += title_h;
  }
  auto baseline = [&](double row_top) { return row_top + row_h / 2 + size * kCapHeight / 2; };
  auto emit_row = [&](const std::vector<std::string>& cells, double row_top, bool bold) {
    double x = x0;
    for (std::size_t c = 0; c < ncols; ++c) {
      if (numeric[c])
        items.push_back(TextItem{cells[c], x + col_w[c] - pad_x, baseline(row_top), size, Anchor::End, bold});
      else
        items.push_back(TextItem{cells[c], x + pad_x, baseline(row_top), size, Anchor::Start, bold});
      x += col_w[c];
    }
  };
  if (empty) {
    items.push_back(TextItem{"(empty table)", x0 + pad_x, baseline(y), size, Anchor::Start, false, false, kTickInk});
    return sc;
  }
  if (has_header) {
    items.push_back(RectItem{x0, y, table_w, row_h, kHeaderFill, std::nullopt, 0});
    emit_row(header, y, true);
    y += row_h;
    items.push_back(PathItem{{{x0, y}, {x0 + table_w, y}}, kInk, 1.3});
  }
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (r % 2 == 1) items.push_back(RectItem{x0, y, table_w, row_h, kStripeFill, std::nullopt, 0});
    emit_row(rows[r], y, false);
    y += row_h;
    const bool last = r + 1 == rows.size();
    items.push_back(PathItem{{{x0, y}, {x0 + table_w, y}}, last ? kInk : kFrame, last ? 1.3 : 0.8});
  }
  return sc;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public API
// ---------------------------------------------------------------------------------------------

Color palette(std::size_t index) { return kPalette[index % std::size(kPalette)]; }

Dash dash_for(std::size_t index) {
  constexpr Dash kDashes[] = {Dash::Solid, Dash::Dashed, Dash::Dotted};
  return kDashes[index / std::size(kPalette) % std::size(kDashes)];
}

Ticks nice_ticks(double lo, double hi, int max_ticks) {
  Ticks t;
  if (!std::isfinite(lo) || !std::isfinite(hi)) return t;
  if (lo > hi) std::swap(lo, hi);
  max_ticks = std::max(2, max_ticks);
  if (lo == hi) {
    t.values = {lo};
    t.labels = {format_tick(lo, lo == 0 ? 1 : std::abs(lo) / 10)};
    return t;
  }
  const double span = hi / 2 - lo / 2;  // half span: no overflow near the limits of double
  // Start one decade below the step that gives about max_ticks ticks, walk up 1, 2, 5, 10, ...
  double p = std::pow(10.0, std::floor(std::log10(span) + std::log10(2.0 / max_ticks)) - 1);
  constexpr double kEps = 1e-9;
  for (int guard = 0; guard < 64; ++guard) {
    for (double m : {1.0, 2.0, 5.0}) {
      const double step = m * p;
      const double i0 = std::ceil(lo / step - kEps), i1 = std::floor(hi / step + kEps);
      if (i1 - i0 + 1 > max_ticks) continue;
      t.step = step;
      for (double i = i0; i <= i1; ++i) {
        const double v = i == 0 ? 0.0 : i * step;
        t.values.push_back(v);
        t.labels.push_back(format_tick(v, step));
      }
      return t;
    }
    p *= 10;
  }
  return t;
}

double PlotArea::px(double x) const { return left + (x - x_min) / (x_max - x_min) * width; }

double PlotArea::py(double y) const {
  if (log_y) {
    if (!(y > 0)) return kNaN;
    const double l0 = std::log10(y_min), l1 = std::log10(y_max);
    return top + height - (std::log10(y) - l0) / (l1 - l0) * height;
  }
  return top + height - (y - y_min) / (y_max - y_min) * height;
}

Figure::Figure(std::string title, std::string xlabel, std::string ylabel)
    : title_(std::move(title)), xlabel_(std::move(xlabel)), ylabel_(std::move(ylabel)) {}

Figure& Figure::line(std::string label, std::vector<double> x, std::vector<double> y, std::optional<Color> color,
                     bool markers, std::optional<Dash> dash) {
  if (x.size() != y.size())
    throw std::invalid_argument(fmt::format("plot line \"{}\": {} x values but {} y values", label, x.size(), y.size()));
  Series s;
  s.label = std::move(label);
  s.x = std::move(x);
  s.y = std::move(y);
  s.color = color.value_or(palette(series_.size()));
  s.dash = dash.value_or(dash_for(series_.size()));
  s.markers = markers;
  series_.push_back(std::move(s));
  return *this;
}

Figure& Figure::histogram(std::string label, const std::vector<double>& values, int bins,
                          std::optional<std::pair<double, double>> range, std::optional<Color> color) {
  if (hist_bins_ == 0) {
    // The first histogram fixes the bins the others share.
    if (bins <= 0) throw std::invalid_argument(fmt::format("plot histogram \"{}\": {} bins", label, bins));
    double lo, hi;
    if (range) {
      lo = range->first;
      hi = range->second;
      if (!std::isfinite(lo) || !std::isfinite(hi) || !(hi > lo))
        throw std::invalid_argument(fmt::format("plot histogram \"{}\": range [{}, {}] is empty", label, lo, hi));
    } else {
      Range r;
      for (double v : values)
        if (std::isfinite(v)) r.add(v);
      lo = r.empty() ? 0 : r.lo;
      hi = r.empty() ? 1 : r.hi;
      if (hi == lo) {  // all values equal: one unit-wide range centred on them
        lo -= 0.5;
        hi += 0.5;
      }
      if (!std::isfinite(hi - lo)) {
        lo = std::max(lo, -1e300);
        hi = std::min(hi, 1e300);
      }
    }
    hist_bins_ = bins;
    hist_range_ = {lo, hi};
  }
  const auto [lo, hi] = *hist_range_;
  const double width = (hi - lo) / hist_bins_;
  Series s;
  s.label = std::move(label);
  s.bars = true;
  s.bin_width = width;
  s.color = color.value_or(palette(series_.size()));
  s.y.assign(hist_bins_, 0.0);
  for (int b = 0; b < hist_bins_; ++b) s.x.push_back(lo + b * width);
  for (double v : values) {
    if (!std::isfinite(v) || v < lo || v > hi) continue;  // outside the shared range
    // Bins are [left, right); the last one includes the range's upper end.
    const int b = std::min(hist_bins_ - 1, static_cast<int>((v - lo) / width));
    s.y[std::max(0, b)] += 1;
  }
  series_.push_back(std::move(s));
  return *this;
}

Figure& Figure::log_y(bool on) {
  log_y_ = on;
  return *this;
}

Figure& Figure::size(int width, int height) {
  if (width < 160 || height < 120 || width > 16000 || height > 16000)
    throw std::invalid_argument(fmt::format("plot size {} x {}: expected 160..16000 x 120..16000 pixels", width, height));
  width_ = width;
  height_ = height;
  return *this;
}

PlotArea Figure::plot_area() const {
  return layout_figure({title_, xlabel_, ylabel_, series_, log_y_, width_, height_}).area;
}

void Figure::save(const std::filesystem::path& path) const {
  format_of(path);
  write_scene(layout_figure({title_, xlabel_, ylabel_, series_, log_y_, width_, height_}).scene, path);
}

void save_table(const std::filesystem::path& path, const std::string& title, const std::vector<std::string>& header,
                const std::vector<std::vector<std::string>>& rows) {
  format_of(path);
  write_scene(layout_table(title, header, rows), path);
}

}  // namespace fvl::plot

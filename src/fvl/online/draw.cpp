#include "fvl/online/draw.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include <fmt/format.h>
#include <opencv2/freetype.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"

namespace fvl::draw {

namespace fs = std::filesystem;

namespace {

cv::Scalar bgr(const Color& c) { return {double(c[2]), double(c[1]), double(c[0])}; }

// Anti-aliased text: DejaVu through FreeType when the font is installed (fonts-dejavu-core), else
// OpenCV's Hershey font. One per thread: FreeType faces are not shared across threads.
class Font {
 public:
  static Font& instance() {
    thread_local Font f;
    return f;
  }
  cv::Size size(const std::string& text, int px) {
    int baseline = 0;
    if (ft_) return ft_->getTextSize(text, px, -1, &baseline);
    auto s = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, px / 30.0, thickness(px), &baseline);
    return {s.width, s.height};
  }
  /// `origin`: the left end of the baseline.
  void put(cv::Mat& img, const std::string& text, cv::Point origin, int px, const cv::Scalar& color) {
    if (ft_) {
      ft_->putText(img, text, origin, px, color, -1, cv::LINE_AA, true);
      return;
    }
    cv::putText(img, text, origin, cv::FONT_HERSHEY_SIMPLEX, px / 30.0, color, thickness(px), cv::LINE_AA);
  }

 private:
  Font() {
    const char* env = std::getenv("FVL_FONT");
    for (const char* path : {env, "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                             "/usr/share/fonts/TTF/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf",
                             "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf"}) {
      std::error_code ec;
      if (!path || !*path || !fs::is_regular_file(path, ec)) continue;
      try {
        auto ft = cv::freetype::createFreeType2();
        ft->loadFontData(path, 0);
        ft_ = ft;
        return;
      } catch (const cv::Exception&) {
        // not a font FreeType reads: the next one
      }
    }
  }
  static int thickness(int px) { return std::max(1, px / 14); }
  cv::Ptr<cv::freetype::FreeType2> ft_;
};

// Sub-pixel positions for OpenCV's drawing (shift = 4 fractional bits).
constexpr int kShift = 4;
cv::Point fix(double x, double y) { return {int(std::lround(x * (1 << kShift))), int(std::lround(y * (1 << kShift)))}; }

struct Pen {
  double s;  // scale
  int w(double px) const { return std::max(1, int(std::lround(px * s))); }
};

// A line with a dark edge under it, readable on any background.
void edged_polyline(cv::Mat& img, const std::vector<cv::Point>& pts, const Color& c, int width) {
  if (pts.size() < 2) return;
  const std::vector<std::vector<cv::Point>> poly{pts};
  cv::polylines(img, poly, false, cv::Scalar(0, 0, 0), width + 2, cv::LINE_AA, kShift);
  cv::polylines(img, poly, false, bgr(c), width, cv::LINE_AA, kShift);
}

void edged_box(cv::Mat& img, const Box& b, const Color& c, int width) {
  const cv::Point p1 = fix(b.x1(), b.y1()), p2 = fix(b.x2(), b.y2());
  cv::rectangle(img, p1, p2, cv::Scalar(0, 0, 0), width + 2, cv::LINE_AA, kShift);
  cv::rectangle(img, p1, p2, bgr(c), width, cv::LINE_AA, kShift);
}

void dot(cv::Mat& img, double x, double y, const Color& c, double radius) {
  cv::circle(img, fix(x, y), int(std::lround((radius + 1) * (1 << kShift))), cv::Scalar(0, 0, 0), -1, cv::LINE_AA, kShift);
  cv::circle(img, fix(x, y), int(std::lround(radius * (1 << kShift))), bgr(c), -1, cv::LINE_AA, kShift);
}

// A future path: from the current centre through the future centres, a dot at each, and the
// box of the last frame.
// Every sampling model's futures of the scene: thin paths of centres from X_t and a dot at each
// end, drawn on one copy of the frame and blended once at half strength, so that the fans show
// where the futures crowd. Under every track's own drawing.
void draw_samples(cv::Mat& img, const std::vector<const TrackScene*>& tracks, const Style& style, const Pen& pen) {
  cv::Mat layer;
  for (const TrackScene* t : tracks)
    for (const auto& p : t->predictions)
      for (const auto& future : p.samples) {
        if (future.empty()) continue;
        if (layer.empty()) layer = img.clone();
        const Color& c = style.model_color(p.model);
        std::vector<cv::Point> pts{fix(t->past.back().cx, t->past.back().cy)};
        for (const Box& b : future) pts.push_back(fix(b.cx, b.cy));
        cv::polylines(layer, pts, false, bgr(c), pen.w(1.0), cv::LINE_AA, kShift);
        dot(layer, future.back().cx, future.back().cy, c, 2.0 * pen.s);
      }
  if (!layer.empty()) cv::addWeighted(layer, 0.55, img, 0.45, 0, img);
}

void draw_future(cv::Mat& img, const Box& now, const std::vector<Box>& future, const Color& c, const Pen& pen,
                 bool thin, bool intermediate) {
  if (future.empty()) return;
  std::vector<cv::Point> pts{fix(now.cx, now.cy)};
  for (const Box& b : future) pts.push_back(fix(b.cx, b.cy));
  edged_polyline(img, pts, c, pen.w(thin ? 1.2 : 2.2));
  if (intermediate)
    for (std::size_t i = 0; i + 1 < future.size(); ++i) {
      const Box& b = future[i];
      cv::rectangle(img, fix(b.x1(), b.y1()), fix(b.x2(), b.y2()), bgr(c), 1, cv::LINE_AA, kShift);
    }
  for (const Box& b : future) dot(img, b.cx, b.cy, c, 2.4 * pen.s);
  edged_box(img, future.back(), c, pen.w(thin ? 1.2 : 2.4));
}

struct LegendLine {
  std::string text;
  Color color;
  int kind;  // 0: caption (no swatch), 1: past, 2: future path
};

std::vector<LegendLine> legend_lines(const Scene& scene, const Style& style) {
  std::vector<LegendLine> lines;
  if (!scene.caption.empty()) lines.push_back({scene.caption, {255, 255, 255}, 0});
  lines.push_back({fmt::format("observed: past {:.1f} s and current box", scene.past_seconds), style.past, 1});
  for (std::size_t m = 0; m < scene.models.size(); ++m) {
    std::size_t samples = 0;
    for (const auto& t : scene.tracks)
      for (const auto& p : t.predictions)
        if (p.model == m) samples = std::max(samples, p.samples.size());
    const std::string fan = samples ? fmt::format(" (thin: {} sampled futures)", samples) : "";
    lines.push_back({fmt::format("{}: predicted next {:.1f} s{}", scene.models[m], scene.horizon_seconds, fan),
                     style.model_color(m), 2});
  }
  lines.push_back({fmt::format("true future {:.1f} s", scene.horizon_seconds), style.truth, 2});
  return lines;
}

double scale_of(const Style& style, int width) { return style.scale > 0 ? style.scale : std::max(0.35, width / 1280.0); }

struct LegendLayout {
  int px, pad, row, swatch;
  cv::Size size;
};

LegendLayout layout(const std::vector<LegendLine>& lines, double s) {
  LegendLayout l;
  l.px = std::max(9, int(std::lround(17 * s)));
  l.pad = std::max(4, int(std::lround(9 * s)));
  l.row = int(std::lround(l.px * 1.45));
  l.swatch = int(std::lround(l.px * 2.6));
  int w = 0;
  for (const auto& line : lines)
    w = std::max(w, Font::instance().size(line.text, l.px).width + (line.kind ? l.swatch + l.pad : 0));
  l.size = {w + 2 * l.pad, int(lines.size()) * l.row + 2 * l.pad - (l.row - l.px) / 2};
  return l;
}

}  // namespace

cv::Size legend_size(const Scene& scene, int width, const Style& style) {
  return layout(legend_lines(scene, style), scale_of(style, width)).size;
}

namespace {
int label_px(double scale) { return std::max(9, int(std::lround(13 * scale))); }

cv::Rect legend_panel(const Scene& scene, cv::Size image, const Style& style) {
  const double s = scale_of(style, image.width);
  const auto l = layout(legend_lines(scene, style), s);
  const int margin = int(std::lround(10 * s));
  return cv::Rect(margin, margin, l.size.width, l.size.height) & cv::Rect(0, 0, image.width, image.height);
}

// Far (small) vehicles first: the near ones, drawn last, stay on top.
std::vector<const TrackScene*> far_to_near(const Scene& scene) {
  std::vector<const TrackScene*> order;
  for (const auto& t : scene.tracks)
    if (!t.past.empty()) order.push_back(&t);
  std::stable_sort(order.begin(), order.end(),
                   [](const TrackScene* a, const TrackScene* b) { return a->past.back().h < b->past.back().h; });
  return order;
}
}  // namespace

std::vector<std::pair<int, cv::Rect>> place_labels(const Scene& scene, cv::Size image, const Style& style) {
  const double s = scale_of(style, image.width);
  const int px = label_px(s), gap = int(std::lround(4 * s));
  const cv::Rect frame(0, 0, image.width, image.height);
  std::vector<cv::Rect> taken{legend_panel(scene, image, style)};
  std::vector<std::pair<int, cv::Rect>> placed;
  const auto order = far_to_near(scene);
  for (auto it = order.rbegin(); it != order.rend(); ++it) {  // nearest first: it gets the best place
    const Box& now = (*it)->past.back();
    const cv::Size ts = Font::instance().size(fmt::format("#{}", (*it)->id), px);
    const int w = ts.width + 3, h = ts.height + 5;
    const int left = int(std::lround(now.x1())) - 1, right = int(std::lround(now.x2())) - w + 1;
    const int above = int(std::lround(now.y1())) - gap - h, below = int(std::lround(now.y2())) + gap;
    for (const cv::Point at : {cv::Point(left, above), cv::Point(right, above), cv::Point(left, below),
                               cv::Point(right, below)}) {
      const cv::Rect r(at, cv::Size(w, h));
      if ((r & frame) != r) continue;
      if (std::any_of(taken.begin(), taken.end(), [&](const cv::Rect& o) { return (r & o).area() > 0; })) continue;
      taken.push_back(r);
      placed.emplace_back((*it)->id, r);
      break;
    }
  }
  return placed;
}

void draw_scene(cv::Mat& img, const Scene& scene, const Style& style) {
  if (img.empty() || img.type() != CV_8UC3) throw std::invalid_argument("draw_scene: needs a BGR 8-bit image");
  const Pen pen{scale_of(style, img.cols)};
  const auto lines = legend_lines(scene, style);
  const auto l = layout(lines, pen.s);
  const int margin = int(std::lround(10 * pen.s));
  const cv::Rect panel = legend_panel(scene, img.size(), style);
  const auto tracks = far_to_near(scene);
  draw_samples(img, tracks, style, pen);
  for (const TrackScene* t : tracks) {
    const Box& now = t->past.back();
    // Past trail and the current box.
    std::vector<cv::Point> trail;
    for (const Box& b : t->past) trail.push_back(fix(b.cx, b.cy));
    edged_polyline(img, trail, style.past, pen.w(1.8));
    for (std::size_t i = 0; i + 1 < t->past.size(); ++i) dot(img, t->past[i].cx, t->past[i].cy, style.past, 1.8 * pen.s);
    edged_box(img, now, style.past, pen.w(2.6));
    // Truth under the predictions, so that a perfect prediction covers it.
    draw_future(img, now, t->truth, style.truth, pen, false, style.intermediate_boxes);
    for (const auto& p : t->predictions)
      draw_future(img, now, p.boxes, style.model_color(p.model), pen, p.warming_up, style.intermediate_boxes);
  }
  const int px = label_px(pen.s);
  for (const auto& [id, r] : place_labels(scene, img.size(), style)) {
    cv::rectangle(img, r, cv::Scalar(0, 0, 0), -1);
    Font::instance().put(img, fmt::format("#{}", id), cv::Point(r.x + 1, r.y + r.height - 3), px, bgr(style.past));
  }
  // Legend, top left, on a translucent dark panel.
  if (panel.area() > 0) {
    cv::Mat roi = img(panel);
    cv::Mat dark(roi.size(), roi.type(), cv::Scalar(0, 0, 0));
    cv::addWeighted(roi, 0.4, dark, 0.6, 0, roi);
  }
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const auto& line = lines[i];
    const int base = margin + l.pad + int(i) * l.row + l.px * 4 / 5;
    const int mid = base - l.px * 3 / 8;
    int x = margin + l.pad;
    if (line.kind == 1) {
      std::vector<cv::Point> pts{fix(x, mid), fix(x + l.swatch * 0.45, mid)};
      edged_polyline(img, pts, line.color, pen.w(1.8));
      dot(img, x, mid, line.color, 1.8 * pen.s);
      cv::rectangle(img, fix(x + l.swatch * 0.5, mid - l.px * 0.35), fix(x + l.swatch * 0.95, mid + l.px * 0.35),
                    bgr(line.color), pen.w(2), cv::LINE_AA, kShift);
    } else if (line.kind == 2) {
      std::vector<cv::Point> pts{fix(x, mid), fix(x + l.swatch * 0.5, mid)};
      edged_polyline(img, pts, line.color, pen.w(2.2));
      dot(img, x + l.swatch * 0.25, mid, line.color, 2.4 * pen.s);
      cv::rectangle(img, fix(x + l.swatch * 0.55, mid - l.px * 0.35), fix(x + l.swatch * 0.95, mid + l.px * 0.35),
                    bgr(line.color), pen.w(2.4), cv::LINE_AA, kShift);
    }
    if (line.kind) x += l.swatch + l.pad;
    Font::instance().put(img, line.text, {x, base}, l.px, line.kind ? cv::Scalar(255, 255, 255) : cv::Scalar(200, 230, 255));
  }
}

void write_png(const fs::path& path, const cv::Mat& img) {
  std::vector<uchar> bytes;
  if (img.empty() || !cv::imencode(".png", img, bytes)) throw InputError(path.string(), "cannot encode the picture as PNG");
  write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

// ---------------------------------------------------------------------------------------------
struct VideoFile::Writer {
  cv::VideoWriter w;
};

VideoFile::VideoFile(const fs::path& path, cv::Size size, double fps)
    : writer_(std::make_unique<Writer>()), path_(path), size_(size) {
  if (size.width <= 0 || size.height <= 0) throw InputError(path.string(), "video frames must have a positive size");
  if (!(fps > 0)) throw InputError(path.string(), fmt::format("the frame rate must be positive, got {}", fps));
  std::error_code ec;
  if (path.has_parent_path()) fs::create_directories(path.parent_path(), ec);
  const std::string ext = path.extension().string();
  std::vector<std::string> codecs;
  if (ext == ".mp4" || ext == ".m4v" || ext == ".mov")
    codecs = {"avc1", "mp4v"};
  else if (ext == ".avi")
    codecs = {"MJPG"};
  else
    throw InputError(path.string(), "video files are .mp4 (or .m4v, .mov) or .avi");
  // The container follows the extension, so the temporary keeps it: "<dir>/.<name>.partial<ext>".
  temp_ = path.parent_path() / fmt::format(".{}.partial{}", path.stem().string(), ext);  // fmt: GCC 12 warns on +
  for (const auto& c : codecs) {
    const int fourcc = cv::VideoWriter::fourcc(c[0], c[1], c[2], c[3]);
    if (writer_->w.open(temp_.string(), cv::CAP_FFMPEG, fourcc, fps, size) && writer_->w.isOpened()) {
      codec_ = c;
      return;
    }
  }
  fs::remove(temp_, ec);
  throw InputError(path.string(), "this OpenCV cannot write the video (no FFmpeg encoder for " + ext + ")");
}

VideoFile::~VideoFile() {
  if (!closed_) {
    writer_->w.release();
    std::error_code ec;
    fs::remove(temp_, ec);
  }
}

void VideoFile::write(const cv::Mat& img) {
  if (closed_) throw std::logic_error("VideoFile::write after close");
  if (img.size() != size_ || img.type() != CV_8UC3)
    throw InputError(path_.string(), fmt::format("frame {} is {}x{}, the video is {}x{}", frames_ + 1, img.cols, img.rows,
                                                 size_.width, size_.height));
  writer_->w.write(img);
  ++frames_;
}

void VideoFile::close() {
  if (closed_) return;
  writer_->w.release();
  closed_ = true;
  std::error_code ec;
  if (frames_ == 0) {
    fs::remove(temp_, ec);
    throw InputError(path_.string(), "no frames to write");
  }
  commit_file(temp_, path_);
}

}  // namespace fvl::draw

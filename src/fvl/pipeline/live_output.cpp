#include "fvl/pipeline/live_output.hpp"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/highgui.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"

namespace fvl::pipeline {

namespace fs = std::filesystem;

namespace {

using Json = nlohmann::ordered_json;  // the keys in the documented order

// Pixels to the hundredth, as predictions.csv writes them.
double px(double v) { return std::round(v * 100) / 100; }
Json box_json(const Box& b) { return Json::array({px(b.cx), px(b.cy), px(b.w), px(b.h)}); }

}  // namespace

// --- JSON Lines -------------------------------------------------------------------------------

JsonLines::JsonLines(fs::path path) : path_(std::move(path)) {}

JsonLines::~JsonLines() {
  if (own_ && file_) std::fclose(file_);
}

void JsonLines::begin(const RunInfo& info) {
  info_ = info;
  if (path_ == "-") {
    file_ = stdout;
    return;
  }
  if (path_.has_parent_path()) fs::create_directories(path_.parent_path());
  file_ = std::fopen(path_.c_str(), "w");
  if (!file_) throw InputError(path_.string(), std::string("cannot write: ") + std::strerror(errno));
  own_ = true;
}

std::string JsonLines::line(const FrameOutput& out, const RunInfo& info) {
  const Perceived& p = out.perceived;
  Json j;
  j["frame"] = p.frame.number;
  j["index"] = p.frame.index;
  j["time"] = std::round(p.frame.number / info.video.fps * 1e4) / 1e4;
  // The arrival on the wall clock (Unix seconds), to line the predictions up with the car's logs.
  const auto arrival = std::chrono::system_clock::now() -
                       std::chrono::duration_cast<std::chrono::system_clock::duration>(
                           std::chrono::steady_clock::now() - p.frame.arrival);
  j["arrival"] = std::round(std::chrono::duration<double>(arrival.time_since_epoch()).count() * 1e3) / 1e3;
  j["latency_ms"] = std::round(out.latency * 1e4) / 10;  // 0.1 ms
  j["dropped"] = p.dropped_before;
  if (p.pose) j["pose"] = {p.pose->yaw, p.pose->x, p.pose->z};
  Json tracks = Json::array();
  for (const LiveTrack& t : p.tracks) {
    Json tj;
    tj["id"] = t.id;
    tj["confirmed"] = t.confirmed;
    tj["box"] = box_json(t.box);
    Json preds = Json::object();
    for (std::size_t m = 0; m < out.predictions.size(); ++m) {
      const OnlinePredictions& op = *out.predictions[m];
      const int k = op.index_of(t.id);
      if (k < 0) continue;
      Json boxes = Json::array();
      for (const Box& b : op.boxes_of(static_cast<std::size_t>(k))) boxes.push_back(box_json(b));
      Json e;
      e["observed"] = op.observed[static_cast<std::size_t>(k)];
      e["warming_up"] = op.warming_up[static_cast<std::size_t>(k)] != 0;
      e["boxes"] = std::move(boxes);
      if (op.samples > 0) {
        Json futures = Json::array();
        for (const auto& f : op.samples_of(static_cast<std::size_t>(k))) {
          Json one = Json::array();
          for (const Box& b : f) one.push_back(box_json(b));
          futures.push_back(std::move(one));
        }
        e["samples"] = std::move(futures);
      }
      preds[m < info.models.size() ? info.models[m] : fmt::format("model {}", m)] = std::move(e);
    }
    tj["predictions"] = std::move(preds);
    tracks.push_back(std::move(tj));
  }
  j["tracks"] = std::move(tracks);
  return j.dump();
}

void JsonLines::frame(const FrameOutput& out) {
  const std::string l = line(out, info_) + "\n";
  if (std::fwrite(l.data(), 1, l.size(), file_) != l.size() || std::fflush(file_) != 0)
    throw InputError(path_ == "-" ? "standard output" : path_.string(), std::string("cannot write: ") + std::strerror(errno));
}

void JsonLines::end(const RunStats&) {
  if (!file_) return;
  std::fflush(file_);
  if (own_) {
    const bool ok = std::fclose(file_) == 0;
    file_ = nullptr;
    own_ = false;
    if (!ok) throw InputError(path_.string(), std::string("cannot write: ") + std::strerror(errno));
  }
}

// --- Drawn frames -----------------------------------------------------------------------------

LiveVideo::LiveVideo(LiveVideoOptions options) : options_(std::move(options)) {
  if (options_.window && !std::getenv("DISPLAY") && !std::getenv("WAYLAND_DISPLAY"))
    throw InputError(setting("show"), "no display to show the frames on (DISPLAY is not set): write them to a video file (`mp4`) instead");
}

LiveVideo::~LiveVideo() = default;

void LiveVideo::begin(const RunInfo& info) {
  info_ = info;
  if (!options_.mp4.empty() && options_.mp4.has_parent_path()) fs::create_directories(options_.mp4.parent_path());
}

int LiveVideo::frames() const { return file_ ? file_->frames() : 0; }

void LiveVideo::frame(const FrameOutput& out) {
  const Perceived& p = out.perceived;
  if (p.frame.bgr.empty()) return;
  const int number = p.frame.number;
  draw::Scene scene;
  scene.models = info_.models;
  scene.horizon_seconds = info_.future / info_.video.fps;
  scene.past_seconds = info_.past / info_.video.fps;
  scene.caption = fmt::format("{}  frame {}  t = {:.1f} s  {:.0f} ms", info_.video.name, number,
                              number / info_.video.fps, 1000 * out.latency);
  for (const LiveTrack& t : p.tracks) {
    auto& trail = trails_[t.id];
    const int k = static_cast<int>(t.filled.size());
    for (int j = 0; j < k; ++j) trail.emplace_back(number - k + j, t.filled[static_cast<std::size_t>(j)]);
    trail.emplace_back(number, t.box);
    draw::TrackScene ts;
    ts.id = t.id;
    // The run of consecutive frames ending now, at most tau of them.
    std::size_t b = trail.size() - 1;
    while (b > 0 && trail[b - 1].first == trail[b].first - 1 && trail.size() - b < std::size_t(std::max(1, info_.past))) --b;
    for (std::size_t i = b; i < trail.size(); ++i) ts.past.push_back(trail[i].second);
    for (std::size_t m = 0; m < out.predictions.size(); ++m) {
      const OnlinePredictions& op = *out.predictions[m];
      const int i = op.index_of(t.id);
      if (i < 0) continue;
      const auto boxes = op.boxes_of(static_cast<std::size_t>(i));
      ts.predictions.push_back({m, {boxes.begin(), boxes.end()}, op.warming_up[static_cast<std::size_t>(i)] != 0,
                                op.samples_of(static_cast<std::size_t>(i))});
    }
    scene.tracks.push_back(std::move(ts));
  }
  // Forget what no trail reaches any more.
  for (auto it = trails_.begin(); it != trails_.end();) {
    auto& trail = it->second;
    while (!trail.empty() && trail.front().first <= number - std::max(1, info_.past)) trail.erase(trail.begin());
    it = trail.empty() ? trails_.erase(it) : std::next(it);
  }
  cv::Mat img = p.frame.bgr.clone();
  draw::draw_scene(img, scene, options_.style);
  if (!options_.mp4.empty()) {
    if (!file_) file_ = std::make_unique<draw::VideoFile>(options_.mp4, img.size(), info_.video.fps);
    file_->write(img);
  }
  if (options_.window) {
    cv::imshow("fvl", img);
    cv::waitKey(1);
  }
}

void LiveVideo::end(const RunStats&) {
  if (ended_) return;
  ended_ = true;
  if (file_) file_->close();
  if (options_.window) cv::destroyAllWindows();
}

}  // namespace fvl::pipeline

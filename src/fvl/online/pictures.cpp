#include "fvl/online/pictures.hpp"

#include <algorithm>
#include <cmath>
#include <optional>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/online/replay.hpp"

namespace fvl {

namespace fs = std::filesystem;

double best_frame_score(const std::vector<draw::TrackScene>& tracks, std::size_t models, int delta, cv::Size image) {
  const auto inside = [&](const Box& b) {
    return b.x1() >= 0 && b.y1() >= 0 && b.x2() <= image.width && b.y2() <= image.height;
  };
  std::vector<const draw::TrackScene*> whole;
  double clutter = 0;
  for (const auto& t : tracks) {
    // A future box leaving the image is drawn as long lines across it.
    bool leaves = !t.truth.empty() && !inside(t.truth.back());
    for (const auto& p : t.predictions) leaves = leaves || (!p.boxes.empty() && !inside(p.boxes.back()));
    if (leaves) clutter += 0.5;
    if (leaves || t.past.empty() || !inside(t.past.back())) continue;
    if (static_cast<int>(t.truth.size()) < delta || t.predictions.size() != models) continue;
    if (std::any_of(t.predictions.begin(), t.predictions.end(),
                    [&](const draw::ModelBoxes& p) { return p.warming_up || static_cast<int>(p.boxes.size()) < delta; }))
      continue;
    whole.push_back(&t);
  }
  double score = -clutter;
  for (const auto* t : whole) {
    std::vector<Box> ends{t->truth[static_cast<std::size_t>(delta) - 1]};
    for (const auto& p : t->predictions) ends.push_back(p.boxes[static_cast<std::size_t>(delta) - 1]);
    double spread = 0;
    for (std::size_t i = 0; i < ends.size(); ++i)
      for (std::size_t j = 0; j < i; ++j) spread = std::max(spread, center_distance(ends[i], ends[j]));
    score += t->past.back().h / image.height * (1 + spread / (0.05 * image.width));
  }
  for (std::size_t i = 0; i < whole.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (iou(whole[i]->past.back(), whole[j]->past.back()) > 0) score -= 0.5;
  return score;
}

namespace {

// The true future of a tracked box: its own track's (the tracks are the truth), that of the truth
// track it overlaps most (tracks from detections), or none.
class TrueFuture {
 public:
  TrueFuture(const VideoInfo& video, const PictureOptions& options, const VideoReplay& replay, int delta)
      : options_(options), replay_(replay), delta_(delta) {
    for (const Track& t : options.truth_tracks)
      if (t.video == video.name) truth_.push_back(&t);
    truth_replay_.emplace(truth_, std::vector<Pose2>{}, 0, -1, 0);
  }

  std::vector<Box> operator()(const Box& now, int id, int frame) const {
    if (options_.truth == PictureOptions::Truth::None) return {};
    if (options_.truth == PictureOptions::Truth::FromTracks) return replay_.history(id, frame, 1, delta_).future;
    const Track* best = nullptr;
    double best_iou = options_.truth_iou;
    for (const Track* t : truth_) {
      const auto it = std::lower_bound(t->frames.begin(), t->frames.end(), frame);
      if (it == t->frames.end() || *it != frame) continue;
      const double v = iou(now, t->boxes[std::size_t(it - t->frames.begin())]);
      if (v >= best_iou) best_iou = v, best = t;
    }
    return best ? truth_replay_->history(best->id, frame, 1, delta_).future : std::vector<Box>{};
  }

 private:
  const PictureOptions& options_;
  const VideoReplay& replay_;
  int delta_;
  std::vector<const Track*> truth_;
  std::optional<VideoReplay> truth_replay_;
};

// The best frames to show, kept drawn: at most one per tau frames (the better one wins), twice as
// many as asked so that the nearness rule still leaves enough.
class BestFrames {
 public:
  BestFrames(int wanted, int tau) : keep_(static_cast<std::size_t>(std::max(0, wanted)) * 2), tau_(tau) {}
  bool wanted() const { return keep_ > 0; }

  void offer(double score, int frame, const cv::Mat& image) {
    const auto near = [&](const Candidate& c) { return std::abs(c.frame - frame) < tau_; };
    const bool beaten =
        std::any_of(candidates_.begin(), candidates_.end(), [&](const Candidate& c) { return near(c) && c.score >= score; });
    if (score <= 0 || beaten || (candidates_.size() >= keep_ && score <= candidates_.back().score)) return;
    candidates_.erase(std::remove_if(candidates_.begin(), candidates_.end(), near), candidates_.end());
    if (candidates_.size() == keep_) candidates_.pop_back();
    candidates_.push_back({score, frame, image.clone()});
    std::stable_sort(candidates_.begin(), candidates_.end(),
                     [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
  }

  /// Writes the `count` best as <dir>/<frame>.png, best first.
  std::vector<std::pair<int, fs::path>> write(const fs::path& dir, int count) const {
    std::vector<std::pair<int, fs::path>> out;
    for (const Candidate& c : candidates_) {
      if (static_cast<int>(out.size()) >= count) break;
      const fs::path png = dir / fmt::format("{:06d}.png", c.frame);
      draw::write_png(png, c.image);
      out.emplace_back(c.frame, png);
    }
    return out;
  }

 private:
  struct Candidate {
    double score;
    int frame;
    cv::Mat image;
  };
  std::size_t keep_;
  int tau_;
  std::vector<Candidate> candidates_;
};

// predictions.csv's rows of one prediction: one per future step, with the true box when known.
void append_csv_rows(std::string& csv, int frame, const std::string& model, int id, const OnlinePredictions& p, int k,
                     const std::vector<Box>& truth) {
  const auto boxes = p.boxes_of(static_cast<std::size_t>(k));
  for (int i = 0; i < p.future; ++i) {
    const Box& b = boxes[static_cast<std::size_t>(i)];
    csv += fmt::format("{},{},{},{},{},{},{:.2f},{:.2f},{:.2f},{:.2f}", frame, model, id, p.observed[k],
                       int(p.warming_up[k]), i + 1, b.cx, b.cy, b.w, b.h);
    if (i < static_cast<int>(truth.size())) {
      const Box& y = truth[static_cast<std::size_t>(i)];
      csv += fmt::format(",{:.2f},{:.2f},{:.2f},{:.2f}\n", y.cx, y.cy, y.w, y.h);
    } else {
      csv += ",,,,\n";
    }
  }
}

// The drawn video: MP4, or Motion JPEG when this OpenCV has no MP4 encoder; opened at the first frame.
void write_video_frame(std::unique_ptr<draw::VideoFile>& file, const VideoInfo& video, const fs::path& out,
                       const cv::Mat& img, PictureResult& result) {
  if (!file) {
    try {
      result.video = out / (video.name + ".mp4");
      file = std::make_unique<draw::VideoFile>(result.video, img.size(), video.fps);
    } catch (const InputError&) {
      result.video = out / (video.name + ".avi");
      file = std::make_unique<draw::VideoFile>(result.video, img.size(), video.fps);
    }
  }
  file->write(img);
}

}  // namespace

PictureResult draw_predictions(const VideoInfo& video, const std::vector<Track>& tracks, const FrameLoader& load,
                               const std::vector<std::shared_ptr<Predictor>>& models, const PictureOptions& options,
                               ProgressBar* progress) {
  if (models.empty()) throw InputError("--model", "no model to draw");
  if (options.png_every < 1) throw InputError("--png-every", "must be at least 1");
  std::vector<const Track*> mine;
  for (const Track& t : tracks)
    if (t.video == video.name) mine.push_back(&t);
  if (mine.empty()) throw InputError(video.name, "the video has no tracks to predict");
  auto [first, last] = frame_range(mine);
  if (options.first) first = std::max(first, options.first);
  if (options.last) last = std::min(last, options.last);
  if (last < first) throw InputError(video.name, fmt::format("no frames in the range {}..{}", options.first, options.last));

  OnlineOptions oo;
  oo.width = video.width;
  oo.height = video.height;
  oo.history = options.history;
  oo.warm_up = options.warm_up;
  oo.ego = options.ego;
  oo.ego_model = options.ego_model;
  std::vector<OnlinePredictor> online;
  int delta = 0, tau = 0;
  for (const auto& m : models) {
    online.emplace_back(m, oo);
    delta = std::max(delta, online.back().future());
    tau = std::max(tau, online.back().past());
  }
  // Run from the tracks' first frame so that states are warm when the range starts.
  auto [track_first, track_last] = frame_range(mine);
  VideoReplay replay(mine, video_poses(tracks, track_first, track_last), track_first, track_last, delta);
  const TrueFuture true_future(video, options, replay, delta);

  draw::Scene scene;
  // The legend says where an -E model's E came from ("RNN-ED-XOE (predicted E)").
  for (const auto& p : online)
    scene.models.push_back(p.ego_label().empty() ? p.name() : p.name() + " (" + p.ego_label() + ")");
  scene.horizon_seconds = delta / video.fps;
  scene.past_seconds = tau / video.fps;

  PictureResult result;
  fs::create_directories(options.out);
  std::unique_ptr<draw::VideoFile> mp4;
  std::string csv = "frame,model,track,observed,warming_up,step,cx,cy,w,h,true_cx,true_cy,true_w,true_h\n";
  double best_score = -1;
  BestFrames best(options.best_frames, tau);
  std::vector<const OnlinePredictions*> preds(online.size());
  while (auto frame = replay.next()) {
    throw_if_stop_requested(fmt::format("predictions stopped at frame {} of {}..{}; the frames drawn so far are in {} "
                                        "(no predictions.csv): run the same command again to redo them",
                                        frame->number, first, last, options.out.string()));
    for (std::size_t m = 0; m < online.size(); ++m) preds[m] = &online[m].step(*frame);
    if (frame->number < first || frame->number > last) continue;
    scene.tracks.clear();
    scene.caption = fmt::format("{}  frame {}  t = {:.1f} s", video.name, frame->number, frame->number / video.fps);
    // Tracks every model predicts and whose true future is known, and how far they move: the
    // showcase frame has the most of them.
    int complete = 0;
    double motion = 0;
    for (const auto& tb : frame->tracks) {
      const auto h = replay.history(tb.id, frame->number, tau, delta);
      draw::TrackScene ts;
      ts.id = tb.id;
      ts.past = h.past;
      ts.truth = true_future(tb.box, tb.id, frame->number);
      for (std::size_t m = 0; m < online.size(); ++m) {
        const int k = preds[m]->index_of(tb.id);
        if (k < 0) continue;
        const auto boxes = preds[m]->boxes_of(k);
        ts.predictions.push_back({m, {boxes.begin(), boxes.end()}, preds[m]->warming_up[k] != 0});
        ++result.predictions;
        append_csv_rows(csv, frame->number, online[m].name(), tb.id, *preds[m], k, ts.truth);
      }
      if (ts.predictions.size() == online.size() && static_cast<int>(ts.truth.size()) == delta) {
        ++complete;
        motion += center_distance(ts.truth.back(), h.past.back());
      }
      scene.tracks.push_back(std::move(ts));
    }
    cv::Mat img = load(frame->number);
    if (img.cols != video.width || img.rows != video.height)
      throw InputError(fmt::format("{} frame {}", video.name, frame->number),
                       fmt::format("the image is {} x {}, the tracks' video {} x {}", img.cols, img.rows, video.width,
                                   video.height));
    draw::draw_scene(img, scene, options.style);
    if (best.wanted()) best.offer(best_frame_score(scene.tracks, online.size(), delta, img.size()), frame->number, img);
    if (options.video) write_video_frame(mp4, video, options.out, img, result);
    const bool png = options.png && (result.frames % options.png_every == 0);
    const fs::path png_path = options.out / "frames" / fmt::format("{:06d}.png", frame->number);
    if (png) {
      draw::write_png(png_path, img);
      result.pngs.push_back(png_path);
    }
    const double score = complete + motion * 1e-4;
    if (complete > 0 && score > best_score) {
      best_score = score;
      result.showcase_frame = frame->number;
      result.showcase_png = png ? png_path : fs::path();
      if (!png) {  // keep the showcase frame as a picture even when PNGs are thinned out
        result.showcase_png = options.out / "showcase.png";
        draw::write_png(result.showcase_png, img);
      }
    }
    ++result.frames;
    if (progress) progress->advance(1);
  }
  if (mp4) {
    mp4->close();
    result.codec = mp4->codec();
  }
  result.best = best.write(options.out / "best", options.best_frames);
  result.csv = options.out / "predictions.csv";
  write_file_atomic(result.csv, csv);
  return result;
}

}  // namespace fvl

#include "fvl/online/pictures.hpp"

#include <algorithm>
#include <cmath>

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

  std::vector<const Track*> truth_of_video;
  for (const Track& t : options.truth_tracks)
    if (t.video == video.name) truth_of_video.push_back(&t);
  const VideoReplay truth_replay(truth_of_video, {}, 0, -1, 0);
  // The true future of a track at `frame`: its own, or that of the best-matching truth track.
  auto true_future = [&](const Box& now, int id, int frame) -> std::vector<Box> {
    if (options.truth == PictureOptions::Truth::None) return {};
    if (options.truth == PictureOptions::Truth::FromTracks) return replay.history(id, frame, 1, delta).future;
    const Track* best = nullptr;
    double best_iou = options.truth_iou;
    for (const Track* t : truth_of_video) {
      const auto it = std::lower_bound(t->frames.begin(), t->frames.end(), frame);
      if (it == t->frames.end() || *it != frame) continue;
      const double v = iou(now, t->boxes[std::size_t(it - t->frames.begin())]);
      if (v >= best_iou) best_iou = v, best = t;
    }
    return best ? truth_replay.history(best->id, frame, 1, delta).future : std::vector<Box>{};
  };

  draw::Scene scene;
  for (const auto& p : online) scene.models.push_back(p.name());
  scene.horizon_seconds = delta / video.fps;
  scene.past_seconds = tau / video.fps;

  PictureResult result;
  fs::create_directories(options.out);
  std::unique_ptr<draw::VideoFile> mp4;
  std::string csv = "frame,model,track,observed,warming_up,step,cx,cy,w,h,true_cx,true_cy,true_w,true_h\n";
  double best_score = -1;
  // Candidates for the best frames, kept drawn: at most one per tau frames (the better one wins),
  // a few more than asked.
  struct Candidate {
    double score;
    int frame;
    cv::Mat image;
  };
  std::vector<Candidate> candidates;
  const std::size_t keep = static_cast<std::size_t>(std::max(0, options.best_frames)) * 2;
  std::vector<const OnlinePredictions*> preds(online.size());
  while (auto frame = replay.next()) {
    throw_if_stop_requested(fmt::format("predictions stopped at frame {} of {}..{}; the frames drawn so far are in {} "
                                        "(no predictions.csv): run the same command again to redo them",
                                        frame->number, first, last, options.out.string()));
    for (std::size_t m = 0; m < online.size(); ++m) preds[m] = &online[m].step(*frame);
    if (frame->number < first || frame->number > last) continue;
    scene.tracks.clear();
    scene.caption = fmt::format("{}  frame {}  t = {:.1f} s", video.name, frame->number, frame->number / video.fps);
    int complete = 0;
    double motion = 0;
    for (const auto& tb : frame->tracks) {
      const auto h = replay.history(tb.id, frame->number, tau, delta);
      draw::TrackScene ts;
      ts.id = tb.id;
      ts.past = h.past;
      ts.truth = true_future(tb.box, tb.id, frame->number);
      const std::vector<Box>& truth = ts.truth;
      for (std::size_t m = 0; m < online.size(); ++m) {
        const int k = preds[m]->index_of(tb.id);
        if (k < 0) continue;
        const auto boxes = preds[m]->boxes_of(k);
        ts.predictions.push_back({m, {boxes.begin(), boxes.end()}, preds[m]->warming_up[k] != 0});
        ++result.predictions;
        for (int i = 0; i < preds[m]->future; ++i) {
          const Box& b = boxes[i];
          csv += fmt::format("{},{},{},{},{},{},{:.2f},{:.2f},{:.2f},{:.2f}", frame->number, online[m].name(), tb.id,
                             preds[m]->observed[k], int(preds[m]->warming_up[k]), i + 1, b.cx, b.cy, b.w, b.h);
          if (i < static_cast<int>(truth.size())) {
            const Box& y = truth[i];
            csv += fmt::format(",{:.2f},{:.2f},{:.2f},{:.2f}\n", y.cx, y.cy, y.w, y.h);
          } else {
            csv += ",,,,\n";
          }
        }
      }
      if (ts.predictions.size() == online.size() && static_cast<int>(truth.size()) == delta) {
        ++complete;
        motion += center_distance(truth.back(), h.past.back());
      }
      scene.tracks.push_back(std::move(ts));
    }
    cv::Mat img = load(frame->number);
    if (img.cols != video.width || img.rows != video.height)
      throw InputError(fmt::format("{} frame {}", video.name, frame->number),
                       fmt::format("the image is {} x {}, the tracks' video {} x {}", img.cols, img.rows, video.width,
                                   video.height));
    draw::draw_scene(img, scene, options.style);
    if (keep > 0) {
      const double score = best_frame_score(scene.tracks, online.size(), delta, img.size());
      const auto near = [&](const Candidate& c) { return std::abs(c.frame - frame->number) < tau; };
      const bool beaten = std::any_of(candidates.begin(), candidates.end(),
                                      [&](const Candidate& c) { return near(c) && c.score >= score; });
      if (score > 0 && !beaten && (candidates.size() < keep || score > candidates.back().score)) {
        candidates.erase(std::remove_if(candidates.begin(), candidates.end(), near), candidates.end());
        if (candidates.size() == keep) candidates.pop_back();
        candidates.push_back({score, frame->number, img.clone()});
        std::stable_sort(candidates.begin(), candidates.end(),
                         [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
      }
    }
    if (options.video) {
      if (!mp4) {
        try {
          result.video = options.out / (video.name + ".mp4");
          mp4 = std::make_unique<draw::VideoFile>(result.video, img.size(), video.fps);
        } catch (const InputError&) {  // no MP4 encoder in this OpenCV: Motion JPEG
          result.video = options.out / (video.name + ".avi");
          mp4 = std::make_unique<draw::VideoFile>(result.video, img.size(), video.fps);
        }
      }
      mp4->write(img);
    }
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
  for (const Candidate& c : candidates) {
    if (static_cast<int>(result.best.size()) >= options.best_frames) break;
    const fs::path png = options.out / "best" / fmt::format("{:06d}.png", c.frame);
    draw::write_png(png, c.image);
    result.best.emplace_back(c.frame, png);
  }
  result.csv = options.out / "predictions.csv";
  write_file_atomic(result.csv, csv);
  return result;
}

}  // namespace fvl

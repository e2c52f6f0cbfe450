#include "fvl/pipeline/prediction_files.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/setting.hpp"

namespace fvl::pipeline {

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

// The best frames to show, kept drawn: at most one per tau frames (the better one wins), twice as
// many as asked so that the nearness rule still leaves enough.
class PredictionFiles::BestFrames {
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

// A frame waiting for its true future: what it showed and what each model predicted then.
struct PredictionFiles::Pending {
  struct Prediction {
    int id = 0, observed = 0;
    bool warming_up = false;
    std::vector<Box> boxes;
    std::vector<std::vector<Box>> samples;
  };
  int number = 0;
  cv::Mat image;
  std::vector<std::pair<int, Box>> tracks;        ///< (id, X_t) in the frame's order
  std::vector<std::vector<Prediction>> models;   ///< per model
};

PredictionFiles::PredictionFiles(PictureOptions options) : options_(std::move(options)) {
  if (options_.png_every < 1) throw InputError(setting("png_every"), "must be at least 1");
}
PredictionFiles::~PredictionFiles() = default;

void PredictionFiles::begin(const RunInfo& info) {
  if (info.models.empty()) throw InputError(setting("model"), "no model to draw");
  info_ = info;
  delay_ = info.future + std::max(0, options_.max_gap) + 1;
  for (const Track& t : options_.truth_tracks)
    if (t.video == info.video.name) truth_.push_back(&t);
  best_ = std::make_unique<BestFrames>(options_.best_frames, info.past);
  fs::create_directories(options_.out);
  csv_ = "frame,model,track,observed,warming_up,step,cx,cy,w,h,true_cx,true_cy,true_w,true_h\n";
}

void PredictionFiles::frame(const FrameOutput& out) {
  const Perceived& p = out.perceived;
  const int number = p.frame.number;
  for (const LiveTrack& t : p.tracks) {
    auto& h = history_[t.id];
    h[number] = t.box;
    const int k = static_cast<int>(t.filled.size());
    for (int j = 0; j < k; ++j) h[number - k + j] = t.filled[static_cast<std::size_t>(j)];
  }
  const bool drawn = (!options_.first || number >= options_.first) && (!options_.last || number <= options_.last);
  if (drawn) {
    Pending f;
    f.number = number;
    f.image = p.frame.bgr;
    for (const LiveTrack& t : p.tracks) f.tracks.emplace_back(t.id, t.box);
    for (const OnlinePredictions* m : out.predictions) {
      auto& list = f.models.emplace_back();
      for (std::size_t k = 0; k < m->size(); ++k) {
        const auto b = m->boxes_of(k);
        list.push_back({m->ids[k], m->observed[k], m->warming_up[k] != 0, {b.begin(), b.end()}, m->samples_of(k)});
      }
    }
    pending_.push_back(std::move(f));
  }
  while (!pending_.empty() && pending_.front().number + delay_ <= number) {
    draw_frame(pending_.front());
    pending_.erase(pending_.begin());
  }
  // Trails reach tau frames back from the oldest frame still to draw.
  const int keep_from = (pending_.empty() ? number : pending_.front().number) - info_.past - 1;
  for (auto it = history_.begin(); it != history_.end();) {
    auto& h = it->second;
    h.erase(h.begin(), h.lower_bound(keep_from));
    it = h.empty() ? history_.erase(it) : std::next(it);
  }
}

namespace {

// The boxes of `boxes` (a track's, by frame) of the run through `frame`: up to `past` frames
// ending there, and up to `future` frames after it.
void run_around(const std::map<int, Box>& boxes, int frame, int past, int future, std::vector<Box>* before,
                std::vector<Box>* after) {
  const auto at = boxes.find(frame);
  if (at == boxes.end()) return;
  if (before) {
    auto it = at;
    int f = frame;
    std::vector<Box> rev{it->second};
    while (static_cast<int>(rev.size()) < past && it != boxes.begin() && std::prev(it)->first == f - 1) {
      --it, --f;
      rev.push_back(it->second);
    }
    before->assign(rev.rbegin(), rev.rend());
  }
  if (after) {
    int f = frame;
    for (auto it = std::next(at); it != boxes.end() && it->first == f + 1 && static_cast<int>(after->size()) < future;
         ++it, ++f)
      after->push_back(it->second);
  }
}

std::map<int, Box> boxes_by_frame(const Track& t) {
  std::map<int, Box> m;
  for (std::size_t i = 0; i < t.size(); ++i) m.emplace(t.frames[i], t.boxes[i]);
  return m;
}

// predictions.csv's rows of one prediction: one per future step, with the true box when known.
void append_csv_rows(std::string& csv, int frame, const std::string& model, int id, int observed, bool warming_up,
                     const std::vector<Box>& boxes, const std::vector<Box>& truth) {
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    const Box& b = boxes[i];
    csv += fmt::format("{},{},{},{},{},{},{:.2f},{:.2f},{:.2f},{:.2f}", frame, model, id, observed, int(warming_up),
                       i + 1, b.cx, b.cy, b.w, b.h);
    if (i < truth.size()) {
      const Box& y = truth[i];
      csv += fmt::format(",{:.2f},{:.2f},{:.2f},{:.2f}\n", y.cx, y.cy, y.w, y.h);
    } else {
      csv += ",,,,\n";
    }
  }
}

}  // namespace

void PredictionFiles::draw_frame(const Pending& f) {
  const VideoInfo& video = info_.video;
  const int tau = info_.past, delta = info_.future;
  draw::Scene scene;
  scene.models = info_.models;
  scene.horizon_seconds = delta / video.fps;
  scene.past_seconds = tau / video.fps;
  scene.caption = fmt::format("{}  frame {}  t = {:.1f} s", video.name, f.number, f.number / video.fps);
  for (const auto& [id, now] : f.tracks) {
    draw::TrackScene ts;
    ts.id = id;
    if (const auto h = history_.find(id); h != history_.end()) {
      run_around(h->second, f.number, tau, delta, &ts.past,
                 options_.truth == PictureOptions::Truth::FromTracks ? &ts.truth : nullptr);
    }
    if (options_.truth == PictureOptions::Truth::Matched) {
      const Track* best = nullptr;
      double best_iou = options_.truth_iou;
      for (const Track* t : truth_) {
        const auto it = std::lower_bound(t->frames.begin(), t->frames.end(), f.number);
        if (it == t->frames.end() || *it != f.number) continue;
        const double v = iou(now, t->boxes[std::size_t(it - t->frames.begin())]);
        if (v >= best_iou) best_iou = v, best = t;
      }
      if (best) run_around(boxes_by_frame(*best), f.number, 1, delta, nullptr, &ts.truth);
    }
    for (std::size_t m = 0; m < f.models.size(); ++m) {
      const auto hit = std::find_if(f.models[m].begin(), f.models[m].end(), [&](const auto& p) { return p.id == id; });
      if (hit == f.models[m].end()) continue;
      ts.predictions.push_back({m, hit->boxes, hit->warming_up, hit->samples});
      ++result_.predictions;
      append_csv_rows(csv_, f.number, info_.model_names[m], id, hit->observed, hit->warming_up, hit->boxes, ts.truth);
      for (std::size_t k = 0; k < hit->samples.size(); ++k)
        for (std::size_t i = 0; i < hit->samples[k].size(); ++i) {
          const Box& b = hit->samples[k][i];
          samples_csv_ += fmt::format("{},{},{},{},{},{:.2f},{:.2f},{:.2f},{:.2f}\n", f.number, info_.model_names[m], id,
                                      k + 1, i + 1, b.cx, b.cy, b.w, b.h);
        }
    }
    scene.tracks.push_back(std::move(ts));
  }
  cv::Mat img = f.image.clone();
  if (img.cols != video.width || img.rows != video.height)
    throw InputError(fmt::format("{} frame {}", video.name, f.number),
                     fmt::format("the image is {} x {}, the tracks' video {} x {}", img.cols, img.rows, video.width,
                                 video.height));
  draw::draw_scene(img, scene, options_.style);
  const double score = best_frame_score(scene.tracks, f.models.size(), delta, img.size());
  if (best_->wanted()) best_->offer(score, f.number, img);
  if (options_.video) {
    // MP4, or Motion JPEG when this OpenCV has no MP4 encoder; opened at the first frame.
    if (!mp4_) {
      try {
        result_.video = options_.out / (video.name + ".mp4");
        mp4_ = std::make_unique<draw::VideoFile>(result_.video, img.size(), video.fps);
      } catch (const InputError&) {
        result_.video = options_.out / (video.name + ".avi");
        mp4_ = std::make_unique<draw::VideoFile>(result_.video, img.size(), video.fps);
      }
    }
    mp4_->write(img);
  }
  const bool png = options_.png && (result_.frames % options_.png_every == 0);
  const fs::path png_path = options_.out / "frames" / fmt::format("{:06d}.png", f.number);
  if (png) {
    draw::write_png(png_path, img);
    result_.pngs.push_back(png_path);
  }
  if (score > 0 && score > best_score_) {
    best_score_ = score;
    result_.showcase_frame = f.number;
    result_.showcase_png = png ? png_path : fs::path();
    if (!png) {  // keep the showcase frame as a picture even when PNGs are thinned out
      result_.showcase_png = options_.out / "showcase.png";
      draw::write_png(result_.showcase_png, img);
    }
  }
  ++result_.frames;
}

void PredictionFiles::end(const RunStats& stats) {
  if (ended_) return;
  ended_ = true;
  // After an error the frames still waiting are not drawn (their inputs may be what failed).
  if (!stats.failed)
    for (const Pending& f : pending_) draw_frame(f);
  pending_.clear();
  if (mp4_) {
    mp4_->close();
    result_.codec = mp4_->codec();
  }
  result_.best = best_->write(options_.out / "best", options_.best_frames);
  result_.csv = options_.out / "predictions.csv";
  write_file_atomic(result_.csv, csv_);
  if (!samples_csv_.empty()) {
    result_.samples_csv = options_.out / "samples.csv";
    write_file_atomic(result_.samples_csv, "frame,model,track,sample,step,cx,cy,w,h\n" + samples_csv_);
  }
}

}  // namespace fvl::pipeline

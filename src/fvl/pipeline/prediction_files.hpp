#pragma once
// `fvl predict`'s files, as a pipeline sink: every frame drawn in the manner of the paper's Fig. 4
// (online/draw.hpp: the past trail, each model's predicted future, the true future), written as
// PNG frames and an MP4, and every prediction as a CSV row.
//
//   OUT/frames/<frame 6 digits>.png   each drawn frame (every `png_every`-th)
//   OUT/<video>.mp4                   all drawn frames at the video's frame rate (H.264 or MPEG-4;
//                                     OUT/<video>.avi, Motion JPEG, when this OpenCV writes no MP4)
//   OUT/predictions.csv               frame,model,track,observed,warming_up,step,cx,cy,w,h
//                                     (+ true_cx,true_cy,true_w,true_h when the future is known)
//   OUT/samples.csv                   frame,model,track,sample,step,cx,cy,w,h: a sampling model's
//                                     further futures (PredictOptions::samples), when it drew any
//   OUT/best/<frame>.png              the frames that show the most (best_frames)
//
// The true future of a track at frame t is its own boxes of t+1..t+delta (the tracker's later
// boxes: PictureOptions::Truth::FromTracks) or those of the truth track it overlaps most
// (Matched). It is known only delta frames later, and the boxes filled in a gap only when the gap
// ends, so a frame is drawn delta + max_gap + 1 frames after it arrived (its predictions were
// made, and went to the other sinks, when it arrived). Memory: that many frames' images.

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/data/track.hpp"
#include "fvl/online/draw.hpp"
#include "fvl/pipeline/run.hpp"

namespace fvl::pipeline {

struct PictureOptions {
  std::filesystem::path out;
  bool png = true;
  int png_every = 1;        ///< PNG of every n-th drawn frame
  bool video = true;
  int first = 0, last = 0;  ///< frame range to draw; 0: all
  draw::Style style;
  /// Where the true future comes from: the tracks themselves (a track store's, or the tracker's
  /// later boxes), `truth_tracks` matched to each track at the drawn frame by the largest IoU of
  /// at least `truth_iou` (tracked detections against ground truth), or nowhere.
  enum class Truth { FromTracks, Matched, None } truth = Truth::FromTracks;
  std::vector<Track> truth_tracks;
  double truth_iou = 0.5;
  /// Also write the `best_frames` frames that show the most as OUT/best/<frame>.png, at least
  /// tau frames apart (best_frame_score).
  int best_frames = 0;
  /// Frames a track's gap may span before the tracker fills it (its fill_gaps): how much longer
  /// than delta a frame waits for its true future.
  int max_gap = 0;
};

/// How much a drawn frame shows, for choosing pictures as the paper's Fig. 4 does: near vehicles
/// on which the models disagree, not clutter. Over the tracks inside the image with every model's
/// whole prediction and a whole true future inside it: the sum of (box height / image height) x
/// (1 + spread / (5% of the image width)), spread being the largest distance between the last
/// centres of the models' futures and the true one; minus 0.5 per pair of such tracks whose
/// current boxes overlap, and 0.5 per track whose last future box (any model's or the truth's)
/// leaves the image.
double best_frame_score(const std::vector<draw::TrackScene>& tracks, std::size_t models, int delta, cv::Size image);

struct PictureResult {
  int frames = 0;               ///< frames drawn
  std::int64_t predictions = 0; ///< (model, track, frame) predictions drawn
  std::filesystem::path video, csv;
  std::filesystem::path samples_csv;  ///< empty when no model drew samples
  std::string codec;
  std::vector<std::filesystem::path> pngs;
  /// The frame that shows the most: the highest best_frame_score (near vehicles on which the
  /// models disagree; ties: the first). 0 when no frame scores above 0.
  int showcase_frame = 0;
  std::filesystem::path showcase_png;
  /// PictureOptions::best_frames: (frame, PNG) by falling best_frame_score.
  std::vector<std::pair<int, std::filesystem::path>> best;
};

class PredictionFiles : public Sink {
 public:
  explicit PredictionFiles(PictureOptions options);
  ~PredictionFiles() override;
  void begin(const RunInfo& info) override;
  void frame(const FrameOutput& out) override;
  /// Draws the frames still waiting for their future, then closes the video and writes the CSV
  /// and the best frames (after a stop too: every file is whole).
  void end(const RunStats& stats) override;
  bool wants_images() const override { return true; }
  const PictureResult& result() const { return result_; }

 private:
  struct Pending;
  void draw_frame(const Pending& p);
  class BestFrames;

  PictureOptions options_;
  RunInfo info_;
  int delay_ = 0;
  std::vector<Pending> pending_;
  /// Every track's boxes by frame (observed and filled), as far back as a trail reaches.
  std::map<int, std::map<int, Box>> history_;
  std::vector<const Track*> truth_;
  std::unique_ptr<draw::VideoFile> mp4_;
  std::unique_ptr<BestFrames> best_;
  std::string csv_, samples_csv_;
  double best_score_ = -1;
  PictureResult result_;
  bool ended_ = false;
};

}  // namespace fvl::pipeline

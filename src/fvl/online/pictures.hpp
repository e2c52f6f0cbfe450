#pragma once
// `fvl predict`'s work, as a library call the demo shares: several models run online over one
// video's tracks, every frame drawn with the past trail, each model's predicted future and the
// true future (draw.hpp), written as PNG frames, an MP4 and a CSV of every prediction.
//
//   OUT/frames/<frame 6 digits>.png   each drawn frame (every `png_every`-th)
//   OUT/<video>.mp4                   all drawn frames at the video's frame rate (H.264 or MPEG-4;
//                                     OUT/<video>.avi, Motion JPEG, when this OpenCV writes no MP4)
//   OUT/predictions.csv               frame,model,track,observed,warming_up,step,cx,cy,w,h
//                                     (+ true_cx,true_cy,true_w,true_h when the future is known)

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/data/track.hpp"
#include "fvl/models/predictor.hpp"
#include "fvl/online/draw.hpp"
#include "fvl/online/online_predictor.hpp"

namespace fvl {

class ProgressBar;

struct PictureOptions {
  std::filesystem::path out;
  HistoryMode history = HistoryMode::Window;  ///< the paper's model by default (online_predictor.hpp)
  WarmUp warm_up = WarmUp::Wait;
  bool png = true;
  int png_every = 1;      ///< PNG of every n-th frame
  bool video = true;
  int first = 0, last = 0;  ///< frame range to draw; 0: the tracks' own
  draw::Style style;
  /// Where the true future comes from: the tracks themselves (ground-truth tracks, as in a track
  /// store), `truth_tracks` matched to each track at the drawn frame by the largest IoU of at
  /// least `truth_iou` (tracked detections against ground truth), or nowhere.
  enum class Truth { FromTracks, Matched, None } truth = Truth::FromTracks;
  std::vector<Track> truth_tracks;
  double truth_iou = 0.5;
  /// Also write the `best_frames` frames that show the most as OUT/best/<frame>.png, at least
  /// tau frames apart (best_frame_score).
  int best_frames = 0;
  /// The future ego-motion E of RNN-ED-XE/XOE (OnlineOptions::ego); the legend says which.
  EgoSource ego = EgoSource::Planned;
  std::shared_ptr<EgoPredictor> ego_model;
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
  std::int64_t predictions = 0; ///< (model, track, frame) predictions made
  std::filesystem::path video, csv;
  std::string codec;
  std::vector<std::filesystem::path> pngs;
  /// The frame that shows the most: most tracks with both every model's prediction and a whole
  /// true future (ties: the larger true motion). 0 when no frame has one.
  int showcase_frame = 0;
  std::filesystem::path showcase_png;
  /// PictureOptions::best_frames: (frame, PNG) by falling best_frame_score.
  std::vector<std::pair<int, std::filesystem::path>> best;
};

/// Loads frame `number` of the video as BGR 8-bit; throws InputError when it cannot.
using FrameLoader = std::function<cv::Mat(int number)>;

/// Runs `models` online (each its own OnlinePredictor, colour in the given order) over `tracks`
/// (one video's) and draws every frame. Tracks and frames must agree on the image size.
PictureResult draw_predictions(const VideoInfo& video, const std::vector<Track>& tracks, const FrameLoader& load,
                               const std::vector<std::shared_ptr<Predictor>>& models, const PictureOptions& options,
                               ProgressBar* progress = nullptr);

}  // namespace fvl

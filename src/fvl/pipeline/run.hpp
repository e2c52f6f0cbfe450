#pragma once
// The prediction half of the pipeline and the loop that drives both halves: every Perceived
// frame goes through the online predictor of each model (online/online_predictor.hpp), then to
// the sinks (a track store, JSON Lines, drawn frames and video, a window), each as soon as the
// frame is done. The loop measures what a car would: frames per second, and per frame the latency
// from the frame's arrival to its predictions.
//
// A stop request (Ctrl-C, SIGTERM: core/stop.hpp) ends the run at the next frame; so does a
// source that stops delivering. Either way every sink is ended, so every output file is whole.

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "fvl/models/ego_source.hpp"
#include "fvl/online/online_predictor.hpp"
#include "fvl/pipeline/perception.hpp"

namespace fvl {
class Progress;
}

namespace fvl::pipeline {

struct PredictOptions {
  std::vector<std::shared_ptr<Predictor>> models;
  HistoryMode history = HistoryMode::Window;
  WarmUp warm_up = WarmUp::Wait;
  /// Where the -E models' future ego-motion comes from (models/ego_source.hpp); planned needs
  /// Perceived::planned, the poses on record.
  EgoSource ego = EgoSource::Planned;
  std::shared_ptr<EgoPredictor> ego_model{};
  /// Frames a track may miss and go on when it comes back with its gap filled (the tracker's
  /// fill_gaps; OnlineOptions::max_gap).
  int max_gap = 0;
  /// Futures each sampling model draws per track and frame beside its best guess, and their seed
  /// (OnlineOptions::samples, sample_seed).
  int samples = 0;
  std::uint64_t sample_seed = 1;
  /// The learned models' matrix products (OnlineOptions::precision).
  kernels::Precision precision = kernels::Precision::Fp32;
};

/// One online predictor per model, stepped together.
class Predictors {
 public:
  /// InputError when a model cannot run on this video (image size, horizon).
  Predictors(const PredictOptions& options, const VideoInfo& video);

  /// Every model's predictions for the frame, in model order (valid until the next step).
  const std::vector<const OnlinePredictions*>& step(const Perceived& frame);

  std::size_t size() const { return online_.size(); }
  const OnlinePredictor& at(std::size_t m) const { return online_.at(m); }
  /// Legend names: "RNN-ED-XOE (predicted E)", "Conv1D".
  std::vector<std::string> legend() const;
  int past() const { return past_; }      ///< the longest tau of the models
  int future() const { return future_; }  ///< the longest delta
  bool needs_flow() const;
  bool needs_planned_ego() const;
  bool needs_ego_pose() const;

 private:
  std::vector<OnlinePredictor> online_;
  std::vector<const OnlinePredictions*> out_;
  OnlineFrame frame_;
  int past_ = 0, future_ = 0;
};

/// What the sinks learn before the first frame.
struct RunInfo {
  VideoInfo video;
  std::vector<std::string> models;       ///< legend names, in model order ("RNN-ED-XOE (predicted E)")
  std::vector<std::string> model_names;  ///< the models' own names ("RNN-ED-XOE")
  int past = 0, future = 0;              ///< the models' longest tau and delta (0 without models)
  bool live = false;                ///< the frames arrive on their own clock
};

/// One frame, done.
struct FrameOutput {
  const Perceived& perceived;
  std::span<const OnlinePredictions* const> predictions;  ///< one per model
  double latency = 0;  ///< seconds from the frame's arrival to its predictions
};

struct RunStats {
  int frames = 0;
  int dropped = 0;             ///< frames a live source dropped
  std::int64_t predictions = 0;  ///< (model, track, frame) predictions
  double seconds = 0;          ///< wall time of the run
  double latency_p50 = 0, latency_p95 = 0, latency_max = 0;  ///< seconds
  bool stopped = false;        ///< by a stop request
  bool failed = false;         ///< by an error (sinks still end, what they wrote stays whole)
  std::string ended_early;     ///< the source stopped delivering (perception/source.hpp)
  double fps() const { return seconds > 0 ? frames / seconds : 0; }
  /// "268 frames in 20.1 s: 13.3 frames/s, latency p50 61 ms, p95 88 ms, max 140 ms; 0 dropped"
  std::string summary() const;
};

class Sink {
 public:
  virtual ~Sink();
  virtual void begin(const RunInfo& info);
  virtual void frame(const FrameOutput& out) = 0;
  /// Once, after the last frame, a stop or an error: finish and close the outputs.
  virtual void end(const RunStats& stats);
  /// Whether the sink reads Perceived::frame's image (else the run may drop it early).
  virtual bool wants_images() const { return false; }
};

/// Runs `in` through `predictors` (null: no models, perception only) into `sinks` until the
/// frames end or a stop is requested. `progress` advances by one per frame. Errors propagate
/// after every sink was ended.
RunStats run(Perceiver& in, Predictors* predictors, std::span<Sink* const> sinks, Progress* progress = nullptr);

}  // namespace fvl::pipeline

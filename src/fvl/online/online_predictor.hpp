#pragma once
// The online predictor: what a car runs. Each camera frame it takes the tracker's boxes (with
// their flow features O_t and the car's planned ego-motion E when the model reads them)
// and returns, for every live track, its predicted boxes Y_{t+1..t+delta}.
//
// Track life: a track is live while its id appears in consecutive frames, exactly as the offline
// windows never bridge a missing frame (data/window.hpp). A track whose id is absent from a frame
// is held for up to `max_gap` frames (OnlineOptions; 0: it has ended at once): if it comes back
// with its gap filled (TrackedBox::filled: the boxes of the missed frames, interpolated by the
// tracker once it saw the track again, perception/track_builder.hpp), it goes on as if it had
// been seen in every frame, its states advanced through the filled frames first, as the offline
// windows read a track with gap-filled boxes; without them, or after a longer gap, it is a new
// track, from zero state. A jump in the frame number (dropped camera frames) is a gap of every
// track, of the same rules; the car's poses of the skipped frames come in
// OnlineFrame::skipped_poses, or its pose history starts over.
//
// History modes of RNN-ED (the Method's encoders start from h_0 = 0 at the window's first frame):
//  - Window (default): exactly the offline model's tau-frame window at every frame, the paper's
//    model. Each track keeps tau staggered encoder states per stream, started one frame apart and
//    all advanced by one batched step per frame; the one that has seen exactly the last tau frames
//    is decoded, then restarts from zero. tau times the encoder rows of Streaming, in one product
//    instead of tau sequential ones, and the same decoder (measured against re-encoding the last
//    tau inputs: bench_online).
//  - Streaming: one encoder hidden state per track and stream, carried over the whole
//    track, one encoder step per stream per frame, then fusion and the decoder: the cheapest
//    (2 x 1 + delta GRU steps per track and frame). On a track's first tau frames it is exactly
//    the offline model; after that the state has seen more than the tau frames the model was
//    trained on (a GRU forgets, but not exactly), so predictions drift from the offline model's
//    (`fvl eval --online-drift` measures how far on a trained checkpoint).
// The baselines (Linear, ConstAccel), Conv1D and any other Predictor work on the last tau
// observations kept in a ring buffer per track and predict through Predictor::predict on a batch
// of the live tracks: always the offline result (the history mode does not apply).
//
// Tracks with fewer than tau observations ("warming up"):
//  - WarmUp::Wait (default): no prediction until a track has tau frames, the offline model's input;
//  - WarmUp::Early: a prediction from fewer frames where the model can make one, flagged
//    warming_up: RNN-ED from the first frame (encoders over the k < tau frames seen; from the
//    second for the variants reading O, because the first frame of a video takes its O from the
//    pair (1, 2), data/track.hpp), Linear from 2 frames and ConstAccel from 3 (fitted over what
//    was seen); Conv1D (a fixed-length convolution) always waits.
//
// Inputs a model needs and a frame lacks are an InputError naming the frame: flow for RNN-ED-XO/
// XOE and Conv1D; the planned ego-motion E for RNN-ED-XE/XOE; the car's pose (odometry) for
// Conv1D, whose ego stream reads the past ego-motion.
//
// Cost: all live tracks of a frame go through the network in one batch; state and ring buffers
// live in slots reused as tracks come and go (no allocation per track in steady state). Units are
// the models' normalised ones (models/inputs.hpp). Not thread-safe: one predictor per camera.

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fvl/core/setting.hpp"
#include "fvl/data/track.hpp"
#include "fvl/geometry/box.hpp"
#include "fvl/geometry/ego_motion.hpp"
#include "fvl/models/ego_source.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

enum class HistoryMode { Streaming, Window };
/// "streaming", "window" <-> HistoryMode; errors name `where`.
HistoryMode parse_history_mode(const std::string& s, const std::string& where = setting("history"));
std::string to_string(HistoryMode m);

enum class WarmUp { Wait, Early };

struct OnlineOptions {
  int width = 0, height = 0;  ///< image size, pixels (required)
  HistoryMode history = HistoryMode::Window;
  WarmUp warm_up = WarmUp::Wait;
  /// tau and delta for a model that takes any (the baselines; unset: 10 and 10). A learned model
  /// has its own: another value is an InputError.
  std::optional<Horizon> horizon;
  /// Window mode of RNN-ED by re-encoding the last tau inputs through the offline forward pass
  /// (tau sequential encoder steps per frame) instead of staggered states; same predictions. For
  /// the benchmark that chose the default.
  bool reencode_window = false;
  /// Where RNN-ED-XE/XOE's future ego-motion E comes from (models/ego_source.hpp): planned (the
  /// frame's planned_ego), predicted (`ego_model` on the car's last tau poses in this predictor's
  /// own pose history: causal, frames up to t; fewer poses while a video starts) or none (zeros).
  /// Predicted needs every frame's ego_pose instead of a plan.
  EgoSource ego = EgoSource::Planned;
  std::shared_ptr<EgoPredictor> ego_model;
  /// Frames a track may miss and still go on when it comes back with the gap filled (see the
  /// header comment); 0 ends a track at the first frame it misses.
  int max_gap = 0;
  /// Futures K drawn per track and frame from a sampling model (Predictor::stochastic(): the
  /// CVAE), beside its single best guess; 0: none. A deterministic model draws none (its one
  /// future is its prediction).
  int samples = 0;
  /// Seed of the sampled futures: the same frames give the same futures.
  std::uint64_t sample_seed = 1;
  /// The precision of the model's matrix products (Predictor::set_precision: bf16 operands, fp32
  /// accumulation), set on the model when the predictor is made; unset: the model's own.
  std::optional<kernels::Precision> precision;
};

/// One tracked box of a frame.
struct TrackedBox {
  int id = 0;  ///< the tracker's id, unique within the frame
  Box box;     ///< X_t, pixels
  /// The track's boxes of the frames it missed just before this one, filled in by its tracker at
  /// this frame (oldest first: frames number - filled.size() .. number - 1); empty otherwise.
  std::vector<Box> filled = {};
};

/// What the car has at one camera frame.
struct OnlineFrame {
  int number = 0;                   ///< frame number; consecutive frames differ by one
  std::vector<TrackedBox> tracks;   ///< the live tracks' boxes
  std::vector<FlowFeature> flow;    ///< O_t per track, in the order of `tracks`; empty when not computed
  /// With `flow`: per track, the O_t of its filled boxes (one per TrackedBox::filled box).
  std::vector<std::vector<FlowFeature>> filled_flow;
  /// The planned ego-motion E_{t+1..t+delta}: the car's pose at t+i in its frame at t
  /// (geometry/ego_motion.hpp: planned_ego_motion() of the planned poses). Empty when none.
  std::vector<Pose2> planned_ego;
  /// The car's pose at this frame in any fixed frame (odometry); Conv1D's past ego-motion.
  std::optional<Pose2> ego_pose;
  /// After a jump in the frame number: the car's poses of the skipped frames, oldest first
  /// (interpolated by the caller), so that its pose history goes on; empty: it starts over.
  std::vector<Pose2> skipped_poses;
};

/// The predictions of one frame: one entry per live track that has one, in input order.
struct OnlinePredictions {
  int frame = 0;
  int future = 0;                 ///< delta: boxes per track
  std::vector<int> ids;
  std::vector<int> observed;      ///< frames the track has been seen, this one included
  std::vector<char> warming_up;   ///< observed < tau (WarmUp::Early only)
  std::vector<Box> boxes;         ///< Y_{t+1..t+delta} of entry k at [k * future, (k + 1) * future)
  int samples = 0;                ///< K sampled futures per entry (OnlineOptions::samples), or 0
  std::vector<Box> sampled;       ///< future s of entry k at [(k * samples + s) * future, + future)

  std::size_t size() const { return ids.size(); }
  std::span<const Box> boxes_of(std::size_t k) const {
    return {boxes.data() + k * static_cast<std::size_t>(future), static_cast<std::size_t>(future)};
  }
  std::span<const Box> sample_of(std::size_t k, int s) const {
    return {sampled.data() + (k * static_cast<std::size_t>(samples) + static_cast<std::size_t>(s)) * future,
            static_cast<std::size_t>(future)};
  }
  /// Entry k's sampled futures, each Y_{t+1..t+delta} (none without samples).
  std::vector<std::vector<Box>> samples_of(std::size_t k) const;
  /// The entry of track `id`, or -1.
  int index_of(int id) const;
};

class OnlinePredictor {
 public:
  /// `model`: a baseline, a LearnedPredictor (RNN-ED or Conv1D, e.g. from load_predictor) or any
  /// Predictor. Throws InputError for a missing image size or mismatched tau / delta.
  OnlinePredictor(std::shared_ptr<Predictor> model, const OnlineOptions& options);
  ~OnlinePredictor();
  OnlinePredictor(OnlinePredictor&&) noexcept;
  OnlinePredictor& operator=(OnlinePredictor&&) noexcept;

  /// Advances every track by one frame and predicts. The result stays valid until the next call.
  /// Throws InputError naming the frame for missing or malformed inputs, checked before any state
  /// changes (so the caller may skip the frame and go on).
  const OnlinePredictions& step(const OnlineFrame& frame);
  /// Ends every track.
  void reset();

  std::string name() const;
  int past() const;
  int future() const;
  /// What step() requires of a frame.
  bool needs_flow() const;
  bool needs_planned_ego() const;
  bool needs_ego_pose() const;
  /// What E the model reads: "planned E", "predicted E", "no E"; "" for a model without E.
  std::string ego_label() const;
  /// Tracks alive after the last step().
  std::size_t live_tracks() const;
  const OnlineOptions& options() const;

  class Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fvl

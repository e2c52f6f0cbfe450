#include "fvl/online/online_predictor.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <unordered_map>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/text.hpp"
#include "fvl/data/ego_windows.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/model.hpp"

namespace fvl {

HistoryMode parse_history_mode(const std::string& s, const std::string& where) {
  const std::string l = lowercase(s);
  if (l == "streaming") return HistoryMode::Streaming;
  if (l == "window") return HistoryMode::Window;
  throw InputError(where, fmt::format("unknown history mode '{}'; expected streaming or window", s));
}

std::string to_string(HistoryMode m) { return m == HistoryMode::Streaming ? "streaming" : "window"; }

std::vector<std::vector<Box>> OnlinePredictions::samples_of(std::size_t k) const {
  std::vector<std::vector<Box>> out;
  for (int s = 0; s < samples; ++s) {
    const auto f = sample_of(k, s);
    out.emplace_back(f.begin(), f.end());
  }
  return out;
}

int OnlinePredictions::index_of(int id) const {
  for (std::size_t k = 0; k < ids.size(); ++k)
    if (ids[k] == id) return static_cast<int>(k);
  return -1;
}

// ---------------------------------------------------------------------------------------------
class OnlinePredictor::Impl {
 public:
  Impl(std::shared_ptr<Predictor> model, const OnlineOptions& options);
  const OnlinePredictions& step(const OnlineFrame& frame);
  void reset();
  std::size_t live_tracks() const { return live_.size(); }

  std::shared_ptr<Predictor> model_;
  OnlineOptions opt_;
  int tau_ = 10, delta_ = 10;
  bool need_flow_ = false, need_plan_ = false, need_pose_ = false;
  bool reads_e_ = false;  // the model reads E (need_plan_ when E is the frame's plan)
  int ring_ = 0;          // poses kept: max(tau, the ego-motion predictor's tau)
  std::shared_ptr<StreamingModel> rnn_;  // the stateful path; null: predictions from the ring buffers
  int min_early_ = 0;           // fewest frames an Early prediction needs (0: never early)

 private:
  struct Live {
    int slot = 0;
    int observed = 0;  // frames seen, the current one included
    int seen = 0;      // last frame number it was seen in
  };

  void validate(const OnlineFrame& f) const;
  void end_all();
  int acquire_slot();
  void grow(int capacity);
  void zero_state(int slot);
  void catch_up(const OnlineFrame& f);
  // Advances the encoder states of `m` tracks (their slots, and their observation counts with
  // this input included) by one input each (pixels: m boxes, m flow features or none); returns
  // the new states [m * S, hidden] of the X and O streams.
  std::pair<torch::Tensor, torch::Tensor> advance_rnn(int64_t m, const int64_t* slots, const int* observed,
                                                      const float* boxes, const float* flow);
  void store_ring(int slot, int observed, const Box& box, const FlowFeature* flow);
  void step_rnn(const OnlineFrame& f);
  void step_window(const OnlineFrame& f);
  void emit(const OnlineFrame& f);

  // Tracks and their slots.
  std::unordered_map<int, Live> live_;
  std::vector<int> free_;
  int capacity_ = 0;
  bool started_ = false;
  int last_frame_ = 0;

  // Per frame, per input track (reused buffers).
  std::vector<int> slot_, observed_;
  std::vector<int> catching_up_;   // tracks that go on after a filled gap (indices into the frame's)
  std::vector<int> row_;           // row of the track's prediction in result_, or -1
  std::vector<float> result_;      // [rows, delta, 4] pixels
  std::vector<float> sampled_;     // [rows, K, delta, 4] pixels (K = samples_)
  int samples_ = 0;                // futures drawn per row: opt_.samples for a sampling model
  torch::Generator generator_;     // their draws
  mutable std::vector<int> sorted_ids_;  // validate()'s duplicate check

  // Ring buffers of the last tau observations per slot (window engine): [slot][tau][4 | 50].
  std::vector<float> ring_boxes_, ring_flow_;
  std::vector<Pose2> poses_;       // the car's last ring_ poses, ring
  int pose_count_ = 0;
  std::vector<Pose2> plan_;        // this frame's E for the models reading it

  // RNN state per slot: [capacity, S, hidden], S = 1 (Streaming) or tau (Window).
  torch::Tensor hx_, ho_;
  // A model reading the box velocity: each slot's last normalised box [capacity, 4].
  torch::Tensor last_x_;
  std::vector<float> scratch_x_, scratch_o_, scratch_fx_, scratch_fo_;
  std::vector<int64_t> scratch_idx_, scratch_rows_, scratch_fidx_;
  std::vector<int> scratch_fobs_;
  torch::Tensor image_size_;  // [1, 2]

  OnlinePredictions out_;
};

OnlinePredictor::Impl::Impl(std::shared_ptr<Predictor> model, const OnlineOptions& options)
    : model_(std::move(model)), opt_(options) {
  if (!model_) throw std::invalid_argument("OnlinePredictor: null model");
  if (opt_.precision) model_->set_precision(*opt_.precision);
  if (opt_.width <= 0 || opt_.height <= 0)
    throw InputError("online predictor", fmt::format("the image size must be positive, got {} x {}", opt_.width, opt_.height));
  if (opt_.horizon && (opt_.horizon->past < 1 || opt_.horizon->future < 1))
    throw InputError("online predictor", "past and future frames must be at least 1, got " + opt_.horizon->text());
  const std::string name = model_->name();
  // A learned model takes only the tau and delta it was trained on; the others any (10 if not given).
  Horizon h = opt_.horizon.value_or(Horizon{});
  if (const Horizon trained{model_->trained_past(), model_->trained_future()}; trained.past > 0) {
    if (opt_.horizon) check_horizon(trained, *opt_.horizon, name, "the model", "the online predictor");
    h = trained;
  }
  tau_ = h.past;
  delta_ = h.future;
  need_flow_ = model_->uses_flow();
  need_plan_ = model_->uses_planned_ego();
  need_pose_ = model_->uses_ego() && !need_plan_;  // the past ego-motion (Conv1D)
  min_early_ = model_->min_past();
  if (tau_ < min_early_) throw InputError(name, fmt::format("{} needs at least {} past frames", name, min_early_));
  if (auto rnn = model_->streaming_model()) {
    if (!opt_.reencode_window || opt_.history == HistoryMode::Streaming)
      rnn_ = std::move(rnn);
    else if (opt_.warm_up == WarmUp::Early)
      throw InputError(name, "early predictions need the staggered-state Window mode (not reencode_window)");
  }
  if (opt_.warm_up == WarmUp::Wait) min_early_ = 0;
  out_.future = delta_;
  reads_e_ = need_plan_;
  ring_ = tau_;
  if (reads_e_ && opt_.ego != EgoSource::Planned) {
    need_plan_ = false;
    if (opt_.ego == EgoSource::Predicted) {
      if (!opt_.ego_model)
        throw InputError(name, "predicted ego-motion needs an ego-motion predictor (`ego_model=FILE`)");
      need_pose_ = true;
      ring_ = std::max(tau_, opt_.ego_model->past());
    }
  }
  poses_.resize(ring_);
  if (opt_.samples < 0) throw InputError(setting("samples"), fmt::format("must be 0 or more, got {}", opt_.samples));
  samples_ = model_->stochastic() ? opt_.samples : 0;
  out_.samples = samples_;
  generator_ = make_generator(opt_.sample_seed);
  torch::InferenceMode guard;
  image_size_ = torch::tensor({float(opt_.width), float(opt_.height)}).view({1, 2});
}

void OnlinePredictor::Impl::validate(const OnlineFrame& f) const {
  const std::string where = fmt::format("frame {}", f.number);
  if (started_ && f.number <= last_frame_)
    throw InputError(where, fmt::format("frame numbers must increase; the previous frame was {}", last_frame_));
  const std::string name = model_->name();
  for (std::size_t k = 0; k < f.tracks.size(); ++k) {
    const Box& b = f.tracks[k].box;
    if (!b.finite() || b.w <= 0 || b.h <= 0)
      throw InputError(where, fmt::format("track {}: box ({}, {}, {}, {}) is not finite or has non-positive size",
                                          f.tracks[k].id, b.cx, b.cy, b.w, b.h));
  }
  {
    auto& ids = sorted_ids_;
    ids.clear();
    for (const auto& t : f.tracks) ids.push_back(t.id);
    std::sort(ids.begin(), ids.end());
    const auto dup = std::adjacent_find(ids.begin(), ids.end());
    if (dup != ids.end()) throw InputError(where, fmt::format("track id {} appears twice", *dup));
  }
  for (std::size_t k = 0; k < f.tracks.size(); ++k) {
    const TrackedBox& t = f.tracks[k];
    for (const Box& b : t.filled)
      if (!b.finite() || b.w <= 0 || b.h <= 0)
        throw InputError(where, fmt::format("track {}: a filled box ({}, {}, {}, {}) is not finite or has non-positive "
                                            "size", t.id, b.cx, b.cy, b.w, b.h));
    if (t.filled.empty()) continue;
    const auto it = live_.find(t.id);
    const int missing = it == live_.end() ? -1 : f.number - it->second.seen - 1;
    if (missing >= 0 && missing != static_cast<int>(t.filled.size()))
      throw InputError(where, fmt::format("track {}: {} filled boxes for a gap of {} frames (last seen in frame {})",
                                          t.id, t.filled.size(), missing, it->second.seen));
  }
  if (need_flow_) {
    if (f.flow.empty() && !f.tracks.empty())
      throw InputError(where, name + " reads the flow feature O of every track, and the frame has none "
                                     "(compute it, or use a model without O: x, xe, linear, constaccel)");
  }
  if (!f.flow.empty()) {
    if (f.flow.size() != f.tracks.size())
      throw InputError(where, fmt::format("{} flow features for {} tracks", f.flow.size(), f.tracks.size()));
    for (std::size_t k = 0; k < f.flow.size(); ++k)
      for (float v : f.flow[k])
        if (!std::isfinite(v)) throw InputError(where, fmt::format("track {}: flow feature is not finite", f.tracks[k].id));
    if (!f.filled_flow.empty() && f.filled_flow.size() != f.tracks.size())
      throw InputError(where, fmt::format("filled flow features for {} tracks, {} tracks", f.filled_flow.size(),
                                          f.tracks.size()));
    for (std::size_t k = 0; k < f.tracks.size(); ++k) {
      const std::size_t have = f.filled_flow.empty() ? 0 : f.filled_flow[k].size();
      if (have != f.tracks[k].filled.size() && (need_flow_ || have > 0))
        throw InputError(where, fmt::format("track {}: {} flow features for {} filled boxes", f.tracks[k].id, have,
                                            f.tracks[k].filled.size()));
      if (have)
        for (const FlowFeature& o : f.filled_flow[k])
          for (float v : o)
            if (!std::isfinite(v))
              throw InputError(where, fmt::format("track {}: a filled box's flow feature is not finite", f.tracks[k].id));
    }
  }
  if (need_plan_) {
    if (f.planned_ego.empty())
      throw InputError(where, name + " reads the planned ego-motion E, and the frame has none "
                                     "(give the car's plan, or use a model without E: x, xo)");
    if (static_cast<int>(f.planned_ego.size()) != delta_)
      throw InputError(where, fmt::format("the planned ego-motion has {} poses; {} needs {} (t+1 .. t+{})",
                                          f.planned_ego.size(), name, delta_, delta_));
  }
  for (const Pose2& p : f.planned_ego)
    if (!std::isfinite(p.yaw) || !std::isfinite(p.x) || !std::isfinite(p.z))
      throw InputError(where, "the planned ego-motion is not finite");
  if (need_pose_ && !f.ego_pose)
    throw InputError(where, name + (reads_e_ ? " reads the predicted ego-motion, which needs the car's pose at every "
                                              "frame (odometry), and the frame has none"
                                            : " reads the past ego-motion, and the frame has no ego pose (odometry)"));
  if (f.ego_pose && (!std::isfinite(f.ego_pose->yaw) || !std::isfinite(f.ego_pose->x) || !std::isfinite(f.ego_pose->z)))
    throw InputError(where, "the ego pose is not finite");
  for (const Pose2& p : f.skipped_poses)
    if (!std::isfinite(p.yaw) || !std::isfinite(p.x) || !std::isfinite(p.z))
      throw InputError(where, "a skipped frame's ego pose is not finite");
}

void OnlinePredictor::Impl::reset() {
  end_all();
  started_ = false;
}

void OnlinePredictor::Impl::end_all() {
  for (const auto& [id, t] : live_) free_.push_back(t.slot);
  live_.clear();
  pose_count_ = 0;
}

void OnlinePredictor::Impl::grow(int capacity) {
  const int old = capacity_;
  capacity_ = capacity;
  ring_boxes_.resize(std::size_t(capacity) * tau_ * 4);
  if (need_flow_) ring_flow_.resize(std::size_t(capacity) * tau_ * kFlowDim);
  if (rnn_) {
    const int64_t s = opt_.history == HistoryMode::Window ? tau_ : 1;
    auto enlarge = [&](torch::Tensor& pool) {
      auto bigger = torch::zeros({capacity, s, rnn_->state_size()});
      if (pool.defined() && old > 0) bigger.slice(0, 0, old).copy_(pool);
      pool = bigger;
    };
    enlarge(hx_);
    if (need_flow_) enlarge(ho_);
    if (rnn_->reads_box_velocity()) {
      auto bigger = torch::zeros({capacity, 4});
      if (last_x_.defined() && old > 0) bigger.slice(0, 0, old).copy_(last_x_);
      last_x_ = bigger;
    }
  }
  for (int s = capacity - 1; s >= old; --s) free_.push_back(s);
}

int OnlinePredictor::Impl::acquire_slot() {
  if (free_.empty()) grow(std::max(8, capacity_ * 2));
  const int s = free_.back();
  free_.pop_back();
  return s;
}

void OnlinePredictor::Impl::zero_state(int slot) {
  if (!rnn_) return;
  const int64_t row = hx_.size(1) * hx_.size(2);
  std::memset(hx_.data_ptr<float>() + slot * row, 0, row * sizeof(float));
  if (ho_.defined()) std::memset(ho_.data_ptr<float>() + slot * row, 0, row * sizeof(float));
}

const OnlinePredictions& OnlinePredictor::Impl::step(const OnlineFrame& f) {
  validate(f);
  torch::InferenceMode guard;
  const int skipped = started_ ? f.number - last_frame_ - 1 : 0;
  started_ = true;
  last_frame_ = f.number;
  if (skipped > 0) {
    // Dropped camera frames: the car's pose history goes on through their poses, or starts over.
    if (static_cast<int>(f.skipped_poses.size()) == skipped && pose_count_ > 0) {
      for (const Pose2& p : f.skipped_poses) poses_[pose_count_++ % ring_] = p;
    } else {
      pose_count_ = 0;
    }
  }

  // Live tracks: continue (after a filled gap too), start, and (below) end.
  const std::size_t n = f.tracks.size();
  slot_.resize(n);
  observed_.resize(n);
  catching_up_.clear();
  for (std::size_t k = 0; k < n; ++k) {
    const TrackedBox& tb = f.tracks[k];
    auto [it, inserted] = live_.try_emplace(tb.id);
    Live& t = it->second;
    if (inserted) {
      t.slot = acquire_slot();
      t.observed = 0;
      zero_state(t.slot);
    } else {
      const int missing = f.number - t.seen - 1;
      if (missing > 0 && !(missing <= opt_.max_gap && static_cast<int>(tb.filled.size()) == missing)) {
        t.observed = 0;  // a gap not filled: a new track in the same slot
        zero_state(t.slot);
      } else if (missing > 0) {
        catching_up_.push_back(static_cast<int>(k));
      }
    }
    t.seen = f.number;
    slot_[k] = t.slot;
    observed_[k] = t.observed;  // the filled frames and this one are added below
  }
  for (auto it = live_.begin(); it != live_.end();) {
    if (f.number - it->second.seen > opt_.max_gap) {
      free_.push_back(it->second.slot);
      it = live_.erase(it);
    } else {
      ++it;
    }
  }
  if (!catching_up_.empty()) catch_up(f);
  for (std::size_t k = 0; k < n; ++k) observed_[k] = ++live_.at(f.tracks[k].id).observed;

  // The car's poses of consecutive frames (a frame without one restarts the history).
  if (f.ego_pose) {
    poses_[pose_count_ % ring_] = *f.ego_pose;
    ++pose_count_;
  } else {
    pose_count_ = 0;
  }
  // E for the models reading it: the plan, zeros, or the ego-motion predictor on the kept poses.
  plan_ = f.planned_ego;
  if (reads_e_ && opt_.ego == EgoSource::None) plan_.assign(delta_, Pose2{});
  if (reads_e_ && opt_.ego == EgoSource::Predicted) {
    const int k = std::min(pose_count_, opt_.ego_model->past() > 0 ? opt_.ego_model->past() : tau_);
    std::vector<Pose2> past;
    for (int i = 0; i < k; ++i) past.push_back(poses_[(pose_count_ - k + i) % ring_]);
    auto pe = torch::empty({1, k, 3});
    float* p = pe.data_ptr<float>();
    for (const Pose2& q : past_ego_motion(past)) p = put_floats(q, p);
    const auto e = opt_.ego_model->predict(pe, delta_).to(torch::kFloat64).contiguous();
    const double* d = e.data_ptr<double>();
    plan_.resize(delta_);
    for (int i = 0; i < delta_; ++i) plan_[i] = {d[3 * i], d[3 * i + 1], d[3 * i + 2]};
  }

  row_.assign(n, -1);
  result_.clear();
  sampled_.clear();
  if (n > 0) {
    if (rnn_)
      step_rnn(f);
    else
      step_window(f);
  }
  emit(f);
  return out_;
}

void OnlinePredictor::Impl::emit(const OnlineFrame& f) {
  out_.frame = f.number;
  out_.ids.clear();
  out_.observed.clear();
  out_.warming_up.clear();
  out_.boxes.clear();
  out_.sampled.clear();
  for (std::size_t k = 0; k < f.tracks.size(); ++k) {
    if (row_[k] < 0) continue;
    out_.ids.push_back(f.tracks[k].id);
    out_.observed.push_back(observed_[k]);
    out_.warming_up.push_back(observed_[k] < tau_);
    const float* r = result_.data() + std::size_t(row_[k]) * delta_ * 4;
    for (int i = 0; i < delta_; ++i) out_.boxes.push_back({r[4 * i], r[4 * i + 1], r[4 * i + 2], r[4 * i + 3]});
    const float* q = sampled_.data() + std::size_t(row_[k]) * samples_ * delta_ * 4;
    for (int i = 0; i < samples_ * delta_; ++i) out_.sampled.push_back({q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3]});
  }
}

// --- Filled gaps: the states advanced through the filled frames -------------------------------
void OnlinePredictor::Impl::catch_up(const OnlineFrame& f) {
  std::size_t depth = 0;
  for (int k : catching_up_) depth = std::max(depth, f.tracks[k].filled.size());
  // Step d (from the deepest) feeds each track the filled box d frames before this one.
  for (std::size_t d = depth; d >= 1; --d) {
    scratch_fidx_.clear();
    scratch_fobs_.clear();
    scratch_fx_.clear();
    scratch_fo_.clear();
    for (int k : catching_up_) {
      const TrackedBox& tb = f.tracks[k];
      if (tb.filled.size() < d) continue;
      const std::size_t j = tb.filled.size() - d;
      Live& t = live_.at(tb.id);
      t.observed += 1;
      const FlowFeature* o = need_flow_ ? &f.filled_flow[k][j] : nullptr;
      if (rnn_) {
        scratch_fidx_.push_back(t.slot);
        scratch_fobs_.push_back(t.observed);
        scratch_fx_.resize(scratch_fx_.size() + 4);
        put_floats(tb.filled[j], scratch_fx_.data() + scratch_fx_.size() - 4);
        if (o) scratch_fo_.insert(scratch_fo_.end(), o->begin(), o->end());
      } else {
        store_ring(t.slot, t.observed, tb.filled[j], o);
      }
    }
    if (rnn_ && !scratch_fidx_.empty())
      advance_rnn(static_cast<int64_t>(scratch_fidx_.size()), scratch_fidx_.data(), scratch_fobs_.data(),
                  scratch_fx_.data(), need_flow_ ? scratch_fo_.data() : nullptr);
  }
}

// --- RNN-ED: kept encoder states --------------------------------------------------------------
std::pair<torch::Tensor, torch::Tensor> OnlinePredictor::Impl::advance_rnn(int64_t n, const int64_t* slots,
                                                                           const int* observed, const float* boxes,
                                                                           const float* flow) {
  const int64_t H = rnn_->state_size();
  const bool window = opt_.history == HistoryMode::Window;
  const int64_t S = window ? tau_ : 1;
  // Window: the state that starts at this frame (the track's k-th, 0-based) is sub-state k mod tau.
  if (window) {
    float* px = hx_.data_ptr<float>();
    float* po = ho_.defined() ? ho_.data_ptr<float>() : nullptr;
    for (int64_t k = 0; k < n; ++k) {
      const int64_t off = (slots[k] * S + (observed[k] - 1) % tau_) * H;
      std::memset(px + off, 0, H * sizeof(float));
      if (po) std::memset(po + off, 0, H * sizeof(float));
    }
  }
  const auto idx = torch::from_blob(const_cast<int64_t*>(slots), {n}, torch::kLong);
  auto x = model_inputs::normalise_boxes(torch::from_blob(const_cast<float*>(boxes), {n, 1, 4}), image_size_).view({n, 4});
  // In Window mode every sub-state reads the same input, [n * S, width].
  auto per_state = [&](const torch::Tensor& input) {
    return window ? input.unsqueeze(1).expand({n, S, input.size(1)}).reshape({n * S, input.size(1)}) : input;
  };
  // One encoder step per stream.
  auto advance = [&](torch::Tensor& pool, StreamingModel::Stream stream, const torch::Tensor& u) {
    auto h = pool.index_select(0, idx).view({n * S, H});
    auto h1 = rnn_->encode_step(stream, h, u);
    pool.index_copy_(0, idx, h1.view({n, S, H}));
    return h1;
  };
  torch::Tensor u_x;
  if (!last_x_.defined()) {
    u_x = per_state(x);
  } else {
    // [x, dX]: dX = 0 at a track's first frame and, in Window mode, for the sub-state whose
    // window starts at this frame, as at the first frame of a training window.
    auto has_before = torch::empty({n}, torch::kBool);
    bool* pb = has_before.data_ptr<bool>();
    for (int64_t k = 0; k < n; ++k) pb[k] = observed[k] > 1;
    u_x = model_inputs::box_features_step(x, last_x_.index_select(0, idx), has_before);
    if (window) {
      const int64_t w = u_x.size(1);  // 8: the box, then dX
      u_x = u_x.unsqueeze(1).expand({n, S, w}).contiguous();
      float* pu = u_x.data_ptr<float>();
      for (int64_t k = 0; k < n; ++k) std::fill_n(pu + (k * S + (observed[k] - 1) % tau_) * w + 4, 4, 0.0f);
      u_x = u_x.view({n * S, w});
    }
    last_x_.index_copy_(0, idx, x);
  }
  auto h_x = advance(hx_, StreamingModel::Stream::X, u_x);
  torch::Tensor h_o;
  if (flow) {
    auto o = model_inputs::normalise_flow(torch::from_blob(const_cast<float*>(flow), {n, 1, kFlowDim}), image_size_)
                 .view({n, kFlowDim});
    h_o = advance(ho_, StreamingModel::Stream::O, per_state(o));
  }
  return {h_x, h_o};
}

void OnlinePredictor::Impl::step_rnn(const OnlineFrame& f) {
  const int64_t n = static_cast<int64_t>(f.tracks.size());
  const bool window = opt_.history == HistoryMode::Window;
  const int64_t S = window ? tau_ : 1;
  scratch_x_.resize(n * 4);
  scratch_idx_.resize(n);
  for (int64_t k = 0; k < n; ++k) {
    put_floats(f.tracks[k].box, scratch_x_.data() + k * 4);
    scratch_idx_[k] = slot_[k];
  }
  if (need_flow_) {
    scratch_o_.resize(n * kFlowDim);
    for (int64_t k = 0; k < n; ++k) std::copy(f.flow[k].begin(), f.flow[k].end(), scratch_o_.data() + k * kFlowDim);
  }
  auto [h_x, h_o] = advance_rnn(n, scratch_idx_.data(), observed_.data(), scratch_x_.data(),
                                need_flow_ ? scratch_o_.data() : nullptr);

  // Which tracks are decoded, and from which sub-state: the one started tau frames ago (or, while
  // warming up, the one started at the track's first frame).
  scratch_rows_.clear();
  int rows = 0;
  for (int64_t k = 0; k < n; ++k) {
    const int obs = observed_[k];
    if (obs < tau_ && (min_early_ == 0 || obs < min_early_)) continue;
    const int64_t sub = window && obs >= tau_ ? obs % tau_ : 0;
    scratch_rows_.push_back(k * S + sub);
    row_[k] = rows++;
  }
  if (rows == 0) return;
  const auto sel = torch::from_blob(scratch_rows_.data(), {rows}, torch::kLong);
  auto H0 = rnn_->fuse(h_x.index_select(0, sel), h_o.defined() ? h_o.index_select(0, sel) : torch::Tensor());
  torch::Tensor e;
  if (reads_e_) {
    auto plan = torch::empty({1, delta_, 3});
    float* p = plan.data_ptr<float>();
    for (int i = 0; i < delta_; ++i) p = put_floats(plan_[i], p);
    e = model_inputs::normalise_ego(plan).expand({rows, delta_, 3});
  }
  // Y = X_t + offset * (W, H, W, H), in float as offsets_to_boxes() computes it.
  const float scale[4] = {float(opt_.width), float(opt_.height), float(opt_.width), float(opt_.height)};
  const auto to_boxes = [&](const torch::Tensor& offsets, int futures, std::vector<float>& out) {
    out.resize(std::size_t(rows) * futures * delta_ * 4);
    const float* o = offsets.data_ptr<float>();  // [futures, rows, delta, 4]
    for (int64_t k = 0; k < n; ++k) {
      if (row_[k] < 0) continue;
      const float* last = scratch_x_.data() + k * 4;
      for (int s = 0; s < futures; ++s)
        for (int i = 0; i < delta_; ++i)
          for (int c = 0; c < 4; ++c)
            out[((std::size_t(row_[k]) * futures + s) * delta_ + i) * 4 + c] =
                o[((std::size_t(s) * rows + row_[k]) * delta_ + i) * 4 + c] * scale[c] + last[c];
    }
  };
  to_boxes(rnn_->decode(H0, e).contiguous(), 1, result_);
  if (samples_ > 0) to_boxes(rnn_->decode_samples(H0, e, samples_, generator_).contiguous(), samples_, sampled_);
}

// --- Window models: the last tau observations -------------------------------------------------
// A track's observation number `observed` (from 1) goes to ring position (observed - 1) mod tau.
void OnlinePredictor::Impl::store_ring(int slot, int observed, const Box& box, const FlowFeature* flow) {
  const std::size_t pos = std::size_t(slot) * tau_ + (observed - 1) % tau_;
  put_floats(box, ring_boxes_.data() + pos * 4);
  if (flow) std::copy(flow->begin(), flow->end(), ring_flow_.data() + pos * kFlowDim);
}

void OnlinePredictor::Impl::step_window(const OnlineFrame& f) {
  const int n = static_cast<int>(f.tracks.size());
  for (int k = 0; k < n; ++k) store_ring(slot_[k], observed_[k], f.tracks[k].box, need_flow_ ? &f.flow[k] : nullptr);
  // Groups of tracks predicted together: those with a whole window (past = tau), then, for Early,
  // one group per shorter history length.
  std::vector<int> members;
  int rows = 0;
  auto run_group = [&](int past) {
    members.clear();
    for (int k = 0; k < n; ++k)
      if (past == tau_ ? observed_[k] >= tau_ : observed_[k] == past) members.push_back(k);
    if (members.empty()) return;
    const int64_t m = static_cast<int64_t>(members.size());
    WindowBatch b;
    b.past_boxes = torch::empty({m, past, 4});
    b.image_size = image_size_.expand({m, 2});
    float* X = b.past_boxes.data_ptr<float>();
    float* O = nullptr;
    if (need_flow_) {
      b.past_flow = torch::empty({m, past, kFlowDim});
      O = b.past_flow.data_ptr<float>();
    }
    for (int64_t j = 0; j < m; ++j) {
      const int k = members[j];
      // Oldest first: frames observed - past .. observed - 1 of the track.
      for (int i = 0; i < past; ++i) {
        const std::size_t pos = std::size_t(slot_[k]) * tau_ + (observed_[k] - past + i) % tau_;
        std::copy_n(ring_boxes_.data() + pos * 4, 4, X + (j * past + i) * 4);
        if (O) std::copy_n(ring_flow_.data() + pos * kFlowDim, kFlowDim, O + (j * past + i) * kFlowDim);
      }
    }
    if (static_cast<int>(plan_.size()) == delta_) {
      auto plan = torch::empty({1, delta_, 3});
      float* p = plan.data_ptr<float>();
      for (int i = 0; i < delta_; ++i) p = put_floats(plan_[i], p);
      b.planned_ego = plan.expand({m, delta_, 3});
    }
    if (pose_count_ >= past && f.ego_pose) {
      // The poses of the last `past` frames in the car's frame now (make_batch's past_ego).
      auto pe = torch::empty({1, past, 3});
      float* p = pe.data_ptr<float>();
      const Pose2& now = *f.ego_pose;
      for (int i = 0; i < past; ++i) p = put_floats(relative_motion(now, poses_[(pose_count_ - past + i) % ring_]), p);
      b.past_ego = pe.expand({m, past, 3});
    }
    const auto boxes = model_->predict(b, delta_).contiguous();  // [m, delta, 4] pixels
    const float* y = boxes.data_ptr<float>();
    result_.resize(std::size_t(rows + m) * delta_ * 4);
    std::copy_n(y, m * delta_ * 4, result_.data() + std::size_t(rows) * delta_ * 4);
    if (samples_ > 0) {
      // [K, m, delta, 4] to rows of [K, delta, 4].
      const auto futures = model_->predict_samples(b, delta_, samples_, generator_).transpose(0, 1).contiguous();
      sampled_.resize(std::size_t(rows + m) * samples_ * delta_ * 4);
      std::copy_n(futures.data_ptr<float>(), m * samples_ * delta_ * 4,
                  sampled_.data() + std::size_t(rows) * samples_ * delta_ * 4);
    }
    for (int64_t j = 0; j < m; ++j) row_[members[j]] = rows + static_cast<int>(j);
    rows += static_cast<int>(m);
  };
  run_group(tau_);
  if (min_early_ > 0)
    for (int past = min_early_; past < tau_; ++past) run_group(past);
}

// ---------------------------------------------------------------------------------------------
OnlinePredictor::OnlinePredictor(std::shared_ptr<Predictor> model, const OnlineOptions& options)
    : impl_(std::make_unique<Impl>(std::move(model), options)) {}
OnlinePredictor::~OnlinePredictor() = default;
OnlinePredictor::OnlinePredictor(OnlinePredictor&&) noexcept = default;
OnlinePredictor& OnlinePredictor::operator=(OnlinePredictor&&) noexcept = default;

const OnlinePredictions& OnlinePredictor::step(const OnlineFrame& frame) { return impl_->step(frame); }
void OnlinePredictor::reset() { impl_->reset(); }
std::string OnlinePredictor::name() const { return impl_->model_->name(); }
int OnlinePredictor::past() const { return impl_->tau_; }
int OnlinePredictor::future() const { return impl_->delta_; }
bool OnlinePredictor::needs_flow() const { return impl_->need_flow_; }
bool OnlinePredictor::needs_planned_ego() const { return impl_->need_plan_; }
bool OnlinePredictor::needs_ego_pose() const { return impl_->need_pose_; }
std::string OnlinePredictor::ego_label() const {
  if (!impl_->reads_e_) return "";
  switch (impl_->opt_.ego) {
    case EgoSource::Planned: return "planned E";
    case EgoSource::Predicted: return "predicted E";
    case EgoSource::None: return "no E";
  }
  return "";
}
std::size_t OnlinePredictor::live_tracks() const { return impl_->live_tracks(); }
const OnlineOptions& OnlinePredictor::options() const { return impl_->opt_; }

}  // namespace fvl

// The online predictor against the offline models on the same windows: Window mode (RNN-ED),
// the baselines and Conv1D on every window; Streaming on each run's first window; tracks that
// appear, vanish (a gap) and come back, several batched per frame; warm-up; bad inputs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <random>

#include "fvl/core/error.hpp"
#include "support/test_support.hpp"
#include "fvl/models/baselines.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/model.hpp"
#include "fvl/models/rnn_ed.hpp"
#include "fvl/online/online_predictor.hpp"
#include "fvl/perception/track_builder.hpp"

using namespace fvl;

namespace {

constexpr int kWidth = 640, kHeight = 320;

using fvl::test::input_error;

// A synthetic video: the car's poses for frames 1 .. frames + margin, and tracks that start and
// end at different frames, one with a missing frame in the middle.
struct Video {
  int frames = 0;
  std::vector<Pose2> poses;  // poses[f] for frame f (index 0 unused)
  std::vector<Track> tracks;
};

Video make_video(int frames, int margin, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, 1);
  Video v;
  v.frames = frames;
  v.poses.resize(frames + margin + 1);
  double yaw = 0, x = 0, z = 0;
  for (int f = 1; f <= frames + margin; ++f) {
    yaw += 0.02 + 0.01 * noise(rng);
    x += 1.0 * std::cos(yaw);
    z -= 1.0 * std::sin(yaw);
    v.poses[f] = {yaw, x, z};
  }
  // id, first frame, last frame, frame skipped (0: none)
  const int spans[][4] = {{1, 1, frames, 0}, {2, 3, 25, 0}, {5, 10, frames, 21}, {7, 14, 30, 0}, {9, 2, 8, 0}, {11, 30, frames, 0}};
  for (const auto& s : spans) {
    Track t;
    t.video = "v";
    t.id = s[0];
    t.width = kWidth;
    t.height = kHeight;
    double cx = 100 + 40 * s[0], cy = 150 + 5 * s[0], w = 60, h = 40, vx = 3 * noise(rng), vy = noise(rng);
    // A span is cut at the video's last frame (short videos: the poses end there).
    for (int f = s[1]; f <= std::min(s[2], frames); ++f) {
      vx += 0.5 * noise(rng);
      vy += 0.2 * noise(rng);
      cx += vx;
      cy += vy;
      w = std::max(10.0, w + noise(rng));
      h = std::max(8.0, h + 0.5 * noise(rng));
      if (f == s[3]) continue;
      t.frames.push_back(f);
      t.boxes.push_back({cx, cy, w, h});
      FlowFeature o;
      for (auto& c : o) c = float(2 * noise(rng));
      t.flow.push_back(o);
      t.ego.push_back(v.poses[f]);
    }
    v.tracks.push_back(t);
  }
  return v;
}

// The frame the car sees: the boxes of the tracks present (in reverse track order, so the input
// order is not the store's), their flow, its plan E_{t+1..t+delta} and its pose.
OnlineFrame frame_of(const Video& v, int f, int delta) {
  OnlineFrame fr;
  fr.number = f;
  for (auto it = v.tracks.rbegin(); it != v.tracks.rend(); ++it) {
    const auto pos = std::find(it->frames.begin(), it->frames.end(), f);
    if (pos == it->frames.end()) continue;
    const auto i = pos - it->frames.begin();
    fr.tracks.push_back({it->id, it->boxes[i]});
    fr.flow.push_back(it->flow[i]);
  }
  fr.planned_ego = planned_ego_motion(std::vector<Pose2>(v.poses.begin() + f, v.poses.begin() + f + delta + 1));
  fr.ego_pose = v.poses[f];
  return fr;
}

// Offline predictions per (track id, t0 frame): [delta, 4] pixels.
std::map<std::pair<int, int>, torch::Tensor> offline(Predictor& p, const Video& v, int tau, int delta) {
  const WindowSpec spec{tau, delta, 1};
  const auto windows = make_windows(v.tracks, spec);
  const auto batch = make_batch(v.tracks, windows, spec);
  const auto y = p.predict(batch, delta);
  std::map<std::pair<int, int>, torch::Tensor> out;
  for (std::size_t k = 0; k < windows.size(); ++k) {
    const Track& t = v.tracks[windows[k].track];
    out[{t.id, t.frames[windows[k].start + tau - 1]}] = y[k];
  }
  return out;
}

double max_diff(std::span<const Box> a, const torch::Tensor& b) {
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    d = std::max({d, std::abs(a[i].cx - b[i][0].item<double>()), std::abs(a[i].cy - b[i][1].item<double>()),
                  std::abs(a[i].w - b[i][2].item<double>()), std::abs(a[i].h - b[i][3].item<double>())});
  }
  return d;
}

struct Comparison {
  int matched = 0, first_windows = 0;
  double max_diff = 0, max_diff_first = 0, max_diff_later = 0;
  int predictions = 0;
};

// Runs the online predictor over the video and compares with the offline windows.
Comparison compare(OnlinePredictor& online, Predictor& offline_model, const Video& v, int tau, int delta) {
  const auto ref = offline(offline_model, v, tau, delta);
  // First windows: t0 = a run's first frame + tau - 1.
  std::set<std::pair<int, int>> first;
  for (const Track& t : v.tracks)
    for (std::size_t i = 0; i < t.size(); ++i)
      if (i == 0 || t.frames[i] != t.frames[i - 1] + 1) first.insert({t.id, t.frames[i] + tau - 1});
  Comparison c;
  for (int f = 1; f <= v.frames; ++f) {
    const auto& p = online.step(frame_of(v, f, delta));
    c.predictions += static_cast<int>(p.size());
    for (std::size_t k = 0; k < p.size(); ++k) {
      EXPECT_EQ(p.warming_up[k], 0);
      const auto it = ref.find({p.ids[k], f});
      if (it == ref.end()) continue;  // the track ends within delta frames: no offline window
      ++c.matched;
      const double d = max_diff(p.boxes_of(k), it->second);
      c.max_diff = std::max(c.max_diff, d);
      if (first.count({p.ids[k], f})) {
        ++c.first_windows;
        c.max_diff_first = std::max(c.max_diff_first, d);
      } else {
        c.max_diff_later = std::max(c.max_diff_later, d);
      }
    }
  }
  EXPECT_EQ(c.matched, static_cast<int>(ref.size())) << "every offline window has an online prediction";
  return c;
}

std::shared_ptr<LearnedPredictor> learned(const std::string& name, int hidden, int tau, int delta, int seed = 3,
                                           BoxInput box_input = BoxInput::Position) {
  torch::manual_seed(seed);
  ModelConfig config = ModelConfig::from_cli_name(name, hidden, tau, delta);
  config.box_input = box_input;
  return std::make_shared<LearnedPredictor>(make_model(config));
}

// The same with the box velocity input (BoxInput::PositionVelocity).
std::shared_ptr<LearnedPredictor> with_velocity(const std::string& name, int hidden, int tau, int delta) {
  return learned(name, hidden, tau, delta, 3, BoxInput::PositionVelocity);
}

OnlineOptions options(HistoryMode mode, WarmUp warm = WarmUp::Wait) {
  OnlineOptions o;
  o.width = kWidth;
  o.height = kHeight;
  o.history = mode;
  o.warm_up = warm;
  return o;
}

constexpr double kTolerancePx = 2e-3;  // float32 products of different batch shapes

// Windows of make_video(40, .) at tau = 5, delta = 4 (9 frames each), per track run of L frames
// L - 8: track 1 (40 frames) 32, track 2 (23) 15, track 5 (runs of 11 and 19) 3 + 11, track 7 (17)
// 9, track 9 (7) none, track 11 (11) 3.
constexpr int kWindows5x4 = 32 + 15 + 3 + 11 + 9 + 3;
// make_video(45, .) at tau = delta = 10 (20 frames): track 1 (45) 26, track 2 (23) 4, track 5
// (runs of 11 and 24) 0 + 5, the others are shorter than 20.
constexpr int kWindows10x10 = 26 + 4 + 5;

}  // namespace

TEST(OnlinePredictor, WindowModeEqualsTheOfflineModelOnEveryWindow) {
  const int tau = 5, delta = 4;
  const Video v = make_video(40, delta, 11);
  for (const char* variant : {"x", "xe", "xo", "xoe"}) {
    auto model = learned(variant, 24, tau, delta);
    OnlinePredictor online(model, options(HistoryMode::Window));
    const auto c = compare(online, *model, v, tau, delta);
    EXPECT_EQ(c.matched, kWindows5x4) << variant;
    EXPECT_LT(c.max_diff, kTolerancePx) << variant;
  }
  // With the velocity input each staggered sub-state reads dX = 0 at its window's first frame.
  for (const char* variant : {"x", "xoe", "cvae-x"}) {
    auto model = with_velocity(variant, 24, tau, delta);
    OnlinePredictor online(model, options(HistoryMode::Window));
    const auto c = compare(online, *model, v, tau, delta);
    EXPECT_EQ(c.matched, kWindows5x4) << variant << " with velocity";
    EXPECT_LT(c.max_diff, kTolerancePx) << variant << " with velocity";
  }
}

// OnlineOptions::precision goes to the model; bf16 online is the bf16 offline model up to the
// rounding of different batch shapes, and unset it leaves the model's own.
TEST(OnlinePredictor, PrecisionGoesToTheModel) {
  const int tau = 5, delta = 4;
  const Video v = make_video(40, delta, 13);
  auto model = learned("xoe", 24, tau, delta);
  auto o = options(HistoryMode::Window);
  o.precision = kernels::Precision::Bf16;
  OnlinePredictor online(model, o);
  EXPECT_EQ(model->model()->precision(), kernels::Precision::Bf16);
  const auto c = compare(online, *model, v, tau, delta);
  EXPECT_EQ(c.matched, kWindows5x4);
  EXPECT_LT(c.max_diff, 0.5);
  OnlinePredictor unset(model, options(HistoryMode::Streaming));
  EXPECT_EQ(model->model()->precision(), kernels::Precision::Bf16);
}

TEST(OnlinePredictor, ReencodedWindowEqualsTheStaggeredStates) {
  const int tau = 5, delta = 4;
  const Video v = make_video(40, delta, 12);
  for (const auto& model : {learned("xoe", 16, tau, delta), with_velocity("x", 16, tau, delta)}) {
    auto o = options(HistoryMode::Window);
    o.reencode_window = true;
    OnlinePredictor online(model, o);
    const auto c = compare(online, *model, v, tau, delta);
    EXPECT_EQ(c.matched, kWindows5x4) << model->name();
    EXPECT_LT(c.max_diff, kTolerancePx) << model->name();
  }
}

TEST(OnlinePredictor, StreamingEqualsTheOfflineModelOnEachRunsFirstWindowOnly) {
  const int tau = 5, delta = 4;
  const Video v = make_video(40, delta, 13);
  for (const auto& model : {learned("x", 24, tau, delta), learned("xoe", 24, tau, delta), with_velocity("x", 24, tau, delta)}) {
    const std::string variant = model->name() + (model->model()->config().box_input == BoxInput::Position ? "" : " with velocity");
    OnlinePredictor online(model, options(HistoryMode::Streaming));
    const auto c = compare(online, *model, v, tau, delta);
    // Tracks 1, 2, 5 (two runs: the gap restarts it), 7, 11; track 9 is too short for a window.
    EXPECT_EQ(c.first_windows, 6) << variant;
    EXPECT_LT(c.max_diff_first, kTolerancePx) << variant;
    // Later, the carried state has seen more than tau frames: not the offline window.
    EXPECT_GT(c.max_diff_later, 1e-2) << variant;
  }
}

TEST(OnlinePredictor, BaselinesAndConv1DEqualTheOfflineModelOnEveryWindow) {
  {
    const int tau = 5, delta = 4;
    const Video v = make_video(40, delta, 14);
    for (auto model : std::vector<std::shared_ptr<Predictor>>{std::make_shared<LinearBaseline>(), std::make_shared<ConstAccelBaseline>()}) {
      auto o = options(HistoryMode::Streaming);
      o.horizon = Horizon{tau, delta};
      OnlinePredictor online(model, o);
      const auto c = compare(online, *model, v, tau, delta);
      EXPECT_EQ(c.matched, kWindows5x4) << model->name();
      EXPECT_LT(c.max_diff, 1e-3) << model->name();
    }
  }
  {
    const int tau = 10, delta = 10;
    const Video v = make_video(45, delta, 15);
    auto model = learned("conv1d", 16, tau, delta);
    OnlinePredictor online(model, options(HistoryMode::Streaming));
    EXPECT_TRUE(online.needs_ego_pose());
    EXPECT_TRUE(online.needs_flow());
    const auto c = compare(online, *model, v, tau, delta);
    EXPECT_EQ(c.matched, kWindows10x10);
    EXPECT_LT(c.max_diff, kTolerancePx);
  }
}

TEST(OnlinePredictor, TracksWithAFilledGapGoOnAsTheOfflineWindowsReadThem) {
  // Track 5 misses frame 21; its tracker fills the box at frame 22, when it sees it again (a box
  // interpolated with frame 22's, Track::interpolated). The offline windows read the filled box as
  // an input (never as the last one); online, the track is absent at 21, comes back at 22 with the
  // filled box, and goes on: every window's prediction as offline, for each kind of model.
  const int tau = 5, delta = 4;
  Video v = make_video(40, delta, 16);
  Track& t = *std::find_if(v.tracks.begin(), v.tracks.end(), [](const Track& x) { return x.id == 5; });
  const auto at = std::find(t.frames.begin(), t.frames.end(), 22) - t.frames.begin();
  ASSERT_EQ(t.frames[at - 1], 20);
  t.frames.insert(t.frames.begin() + at, 21);
  t.boxes.insert(t.boxes.begin() + at, perception::interpolate_box(t.boxes[at - 1], t.boxes[at], 0.5));
  FlowFeature o{};
  for (std::size_t c = 0; c < o.size(); ++c) o[c] = 0.5f * (t.flow[at - 1][c] + t.flow[at][c]);
  t.flow.insert(t.flow.begin() + at, o);
  t.ego.insert(t.ego.begin() + at, v.poses[21]);
  t.interpolated.assign(t.frames.size(), 0);
  t.interpolated[at] = 1;

  // The frames as the car has them: the filled box comes with frame 22.
  auto causal = [&](int f) {
    OnlineFrame fr = frame_of(v, f, delta);
    fr.tracks.clear();
    fr.flow.clear();
    for (auto it = v.tracks.rbegin(); it != v.tracks.rend(); ++it) {
      const auto pos = std::find(it->frames.begin(), it->frames.end(), f);
      if (pos == it->frames.end()) continue;
      const std::size_t i = static_cast<std::size_t>(pos - it->frames.begin());
      if (it->is_interpolated(i)) continue;
      TrackedBox b{it->id, it->boxes[i]};
      std::vector<FlowFeature> filled_flow;
      for (std::size_t g = i; g > 0 && it->is_interpolated(g - 1); --g) {
        b.filled.insert(b.filled.begin(), it->boxes[g - 1]);
        filled_flow.insert(filled_flow.begin(), it->flow[g - 1]);
      }
      fr.tracks.push_back(b);
      fr.flow.push_back(it->flow[i]);
      fr.filled_flow.push_back(filled_flow);
    }
    return fr;
  };
  std::vector<std::pair<std::shared_ptr<Predictor>, HistoryMode>> models{
      {learned("xoe", 16, tau, delta), HistoryMode::Window},
      {learned("x", 16, tau, delta), HistoryMode::Window},
      {std::make_shared<LinearBaseline>(), HistoryMode::Window},
      {with_velocity("x", 16, tau, delta), HistoryMode::Window}};
  for (auto& [model, mode] : models) {
    auto opt = options(mode);
    if (!model->trained_past()) opt.horizon = Horizon{tau, delta};
    opt.max_gap = 1;
    OnlinePredictor online(model, opt);
    const auto ref = offline(*model, v, tau, delta);
    int matched = 0, across = 0;
    double worst = 0;
    for (int f = 1; f <= v.frames; ++f) {
      const auto& p = online.step(causal(f));
      for (std::size_t k = 0; k < p.size(); ++k) {
        const auto it = ref.find({p.ids[k], f});
        if (it == ref.end()) continue;
        ++matched;
        across += p.ids[k] == 5 && f >= 22 && f < 21 + tau;
        worst = std::max(worst, max_diff(p.boxes_of(k), it->second));
      }
      if (f == 21) {
        EXPECT_EQ(p.index_of(5), -1) << "nothing of track 5 is known at frame 21";
      }
    }
    EXPECT_EQ(matched, static_cast<int>(ref.size())) << model->name() << ": every offline window, online too";
    EXPECT_EQ(across, tau - 1) << model->name() << ": the windows over the filled frame";
    EXPECT_LT(worst, kTolerancePx) << model->name();
  }
  // Without max_gap the track starts over at frame 22, and a gap not matching its fills is an error.
  OnlinePredictor strict(models[2].first, [&] {
    auto opt = options(HistoryMode::Window);
    opt.horizon = Horizon{tau, delta};
    return opt;
  }());
  for (int f = 1; f <= 22; ++f) strict.step(causal(f));
  EXPECT_EQ(strict.step(causal(23)).index_of(5), -1) << "track 5 restarted at frame 22";
  OnlinePredictor lenient(models[2].first, [&] {
    auto opt = options(HistoryMode::Window);
    opt.horizon = Horizon{tau, delta};
    opt.max_gap = 3;
    return opt;
  }());
  for (int f = 1; f <= 19; ++f) lenient.step(causal(f));
  OnlineFrame bad = causal(22);  // frames 20 and 21 missing, one filled box
  const auto e = test::input_error([&] { lenient.step(bad); });
  EXPECT_NE(e.find("track 5: 1 filled boxes for a gap of 2 frames"), std::string::npos) << e;
}

TEST(OnlinePredictor, TracksComeAndGoAndAnIdSeenAgainStartsOver) {
  auto model = std::make_shared<LinearBaseline>();
  auto o = options(HistoryMode::Streaming);
  o.horizon = Horizon{3, 2};
  OnlinePredictor online(model, o);
  auto frame = [](int n, std::vector<int> ids) {
    OnlineFrame f;
    f.number = n;
    for (int id : ids) f.tracks.push_back({id, {100.0 + n + id, 50, 20, 10}});
    return f;
  };
  EXPECT_EQ(online.step(frame(1, {1, 2})).size(), 0u);
  EXPECT_EQ(online.step(frame(2, {1, 2})).size(), 0u);
  auto p = online.step(frame(3, {2, 1, 4}));
  ASSERT_EQ(p.size(), 2u);  // input order, tracks with 3 frames
  EXPECT_EQ(p.ids, (std::vector<int>{2, 1}));
  EXPECT_EQ(p.observed, (std::vector<int>{3, 3}));
  // Linear through x = 100 + n + id: the next two frames continue the line exactly.
  EXPECT_NEAR(p.boxes_of(1)[0].cx, 100 + 4 + 1, 1e-4);
  EXPECT_NEAR(p.boxes_of(1)[1].cx, 100 + 5 + 1, 1e-4);
  EXPECT_EQ(online.live_tracks(), 3u);
  p = online.step(frame(4, {1, 4}));  // track 2 ended
  EXPECT_EQ(online.live_tracks(), 2u);
  EXPECT_EQ(p.ids, (std::vector<int>{1}));
  p = online.step(frame(5, {1, 2, 4}));  // 2 again: a new track
  EXPECT_EQ(p.ids, (std::vector<int>{1, 4}));
  EXPECT_EQ(p.index_of(2), -1);
  EXPECT_EQ(p.index_of(4), 1);
  // A dropped camera frame ends every track.
  p = online.step(frame(7, {1, 2, 4}));
  EXPECT_EQ(p.size(), 0u);
  online.step(frame(8, {1}));
  p = online.step(frame(9, {1}));
  EXPECT_EQ(p.ids, (std::vector<int>{1}));
  EXPECT_EQ(p.observed, (std::vector<int>{3}));
  online.reset();
  EXPECT_EQ(online.live_tracks(), 0u);
  EXPECT_EQ(online.step(frame(1, {1})).size(), 0u);  // after reset, numbering may start over
}

TEST(OnlinePredictor, ManyTracksReuseSlotsAcrossGrowth) {
  // 50 tracks born and dying over 200 frames (more than the initial slots); Window mode must still
  // equal a fresh predictor fed only the one track.
  const int tau = 3, delta = 2;
  auto model = learned("xo", 8, tau, delta);
  OnlinePredictor all(model, options(HistoryMode::Window));
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  std::map<int, OnlinePredictor> single;
  double worst = 0;
  int checked = 0;
  for (int f = 1; f <= 200; ++f) {
    OnlineFrame fr;
    fr.number = f;
    for (int id = 0; id < 50; ++id) {
      const int phase = (f + 7 * id) % 40;
      if (phase >= 25 + id % 10) continue;  // each id lives 25..34 frames out of 40
      fr.tracks.push_back({id, {300.0 + 5 * id + phase, 100.0 + phase * 0.5, 30.0 + id % 5, 20}});
      FlowFeature o;
      for (auto& c : o) c = u(rng);
      fr.flow.push_back(o);
    }
    const auto& p = all.step(fr);
    for (std::size_t k = 0; k < fr.tracks.size(); ++k) {
      const int id = fr.tracks[k].id;
      auto [it, fresh] = single.try_emplace(id, model, options(HistoryMode::Window));
      OnlineFrame one;
      one.number = f;
      one.tracks = {fr.tracks[k]};
      one.flow = {fr.flow[k]};
      const auto& q = it->second.step(one);
      const int at = p.index_of(id);
      ASSERT_EQ(at >= 0, q.size() == 1) << "frame " << f << " id " << id;
      if (at < 0) continue;
      for (int i = 0; i < delta; ++i) {
        worst = std::max(worst, std::abs(p.boxes_of(at)[i].cx - q.boxes_of(0)[i].cx));
        worst = std::max(worst, std::abs(p.boxes_of(at)[i].h - q.boxes_of(0)[i].h));
      }
      ++checked;
    }
  }
  EXPECT_GT(checked, 3000);
  EXPECT_LT(worst, kTolerancePx);
}

TEST(OnlinePredictor, EarlyPredictionsAreFlaggedAndUseWhatWasSeen) {
  const int tau = 5, delta = 4;
  const Video v = make_video(12, delta, 16);
  const Track& t = v.tracks[0];  // frames 1..12
  auto model = learned("xoe", 16, tau, delta);
  auto rnn = std::dynamic_pointer_cast<RnnEd>(model->model());
  for (HistoryMode mode : {HistoryMode::Streaming, HistoryMode::Window}) {
    OnlinePredictor online(model, options(mode, WarmUp::Early));
    for (int f = 1; f < tau; ++f) {
      OnlineFrame fr = frame_of(v, f, delta);
      fr.tracks.resize(1);  // track 1 alone (the last of the reversed order is the first track)
      fr.tracks[0] = {t.id, t.boxes[f - 1]};
      fr.flow = {t.flow[f - 1]};
      const auto& p = online.step(fr);
      if (f == 1) {
        // A model reading O waits for the second frame: the first frame's O comes from the pair
        // (1, 2) (data/track.hpp), which a prediction at frame 1 must not see.
        EXPECT_EQ(p.size(), 0u);
        continue;
      }
      ASSERT_EQ(p.size(), 1u);
      EXPECT_EQ(p.warming_up[0], 1);
      EXPECT_EQ(p.observed[0], f);
      // The encoders over the f frames seen, then the decoder: the model's own stages.
      torch::NoGradGuard ng;
      auto size = torch::tensor({float(kWidth), float(kHeight)}).view({1, 2});
      auto x = torch::empty({1, f, 4});
      auto o = torch::empty({1, f, kFlowDim});
      for (int i = 0; i < f; ++i) {
        const Box& b = t.boxes[i];
        x[0][i] = torch::tensor({float(b.cx), float(b.cy), float(b.w), float(b.h)});
        o[0][i] = torch::from_blob(const_cast<float*>(t.flow[i].data()), {kFlowDim}).clone();
      }
      auto e = torch::empty({1, delta, 3});
      for (int i = 0; i < delta; ++i) e[0][i] = torch::tensor({float(fr.planned_ego[i].yaw), float(fr.planned_ego[i].x), float(fr.planned_ego[i].z)});
      auto off = rnn->decode(rnn->encode(model_inputs::normalise_boxes(x, size), model_inputs::normalise_flow(o, size)),
                             model_inputs::normalise_ego(e));
      WindowBatch b;
      b.past_boxes = x;
      b.image_size = size;
      EXPECT_LT(max_diff(p.boxes_of(0), offsets_to_boxes(off, b)[0]), kTolerancePx) << to_string(mode) << " f " << f;
    }
  }
  // RNN-ED-X (no O) from the first frame.
  {
    OnlinePredictor online(learned("x", 16, tau, delta), options(HistoryMode::Window, WarmUp::Early));
    OnlineFrame fr = frame_of(v, 1, delta);
    fr.tracks.resize(1);
    fr.tracks[0] = {t.id, t.boxes[0]};
    fr.flow.clear();
    EXPECT_EQ(online.step(fr).size(), 1u);
  }
  // Linear from 2 frames, ConstAccel from 3; Conv1D never early.
  for (auto [model, first] : std::vector<std::pair<std::shared_ptr<Predictor>, int>>{
           {std::make_shared<LinearBaseline>(), 2}, {std::make_shared<ConstAccelBaseline>(), 3}}) {
    auto o = options(HistoryMode::Streaming, WarmUp::Early);
    o.horizon = Horizon{tau, delta};
    OnlinePredictor online(model, o);
    for (int f = 1; f <= tau; ++f) {
      OnlineFrame fr;
      fr.number = f;
      fr.tracks = {{t.id, t.boxes[f - 1]}};
      const auto& p = online.step(fr);
      ASSERT_EQ(p.size(), f >= first ? 1u : 0u) << model->name() << " f " << f;
      if (f < first) continue;
      EXPECT_EQ(p.warming_up[0], f < tau);
      WindowBatch b;
      b.past_boxes = torch::empty({1, f, 4});
      for (int i = 0; i < f; ++i) {
        const Box& x = t.boxes[i];
        b.past_boxes[0][i] = torch::tensor({float(x.cx), float(x.cy), float(x.w), float(x.h)});
      }
      EXPECT_LT(max_diff(p.boxes_of(0), model->predict(b, delta)[0]), 1e-3) << model->name() << " f " << f;
    }
  }
  {
    auto conv = learned("conv1d", 8, 10, 10);
    auto o = options(HistoryMode::Streaming, WarmUp::Early);
    OnlinePredictor online(conv, o);
    const Video v10 = make_video(12, 10, 17);
    for (int f = 1; f < 10; ++f) EXPECT_EQ(online.step(frame_of(v10, f, 10)).size(), 0u);
    EXPECT_GT(online.step(frame_of(v10, 10, 10)).size(), 0u);
  }
}

// A sampling model (the CVAE) draws K futures per track and frame beside its single best guess,
// which they leave as it was and which equals the offline model on every window; the draws are
// the seed's, and on a track's first window they are the offline model's own draws.
TEST(OnlinePredictor, SamplingModelDrawsSeededFuturesBesideItsBestGuess) {
  const int tau = 5, delta = 4, K = 6;
  const Video v = make_video(40, delta, 21);
  auto model = learned("cvae-xoe", 16, tau, delta);
  ASSERT_TRUE(model->stochastic());
  struct Mode {
    const char* name;
    HistoryMode history;
    bool reencode;
  };
  for (const Mode m : {Mode{"window", HistoryMode::Window, false}, Mode{"window re-encoded", HistoryMode::Window, true},
                       Mode{"streaming", HistoryMode::Streaming, false}}) {
    auto o = options(m.history);
    o.reencode_window = m.reencode;
    OnlinePredictor plain(model, o);
    if (m.history == HistoryMode::Window) {
      OnlinePredictor check(model, o);
      const auto c = compare(check, *model, v, tau, delta);
      EXPECT_EQ(c.matched, kWindows5x4) << m.name;
      EXPECT_LT(c.max_diff, kTolerancePx) << m.name;
    }
    o.samples = K;
    o.sample_seed = 9;
    OnlinePredictor sampled(model, o), again(model, o);
    o.sample_seed = 10;
    OnlinePredictor other(model, o);
    int entries = 0;
    double spread = 1e9, seed_change = 0;
    for (int f = 1; f <= v.frames; ++f) {
      const OnlineFrame fr = frame_of(v, f, delta);
      const auto& p0 = plain.step(fr);
      const auto& p = sampled.step(fr);
      const auto& p2 = again.step(fr);
      const auto& p3 = other.step(fr);
      ASSERT_EQ(p.size(), p0.size()) << m.name << " frame " << f;
      EXPECT_EQ(p0.samples, 0);
      EXPECT_EQ(p.samples, K);
      ASSERT_EQ(p.sampled.size(), p.size() * K * delta);
      for (std::size_t i = 0; i < p.boxes.size(); ++i) EXPECT_EQ(p.boxes[i].cx, p0.boxes[i].cx) << m.name;
      for (std::size_t i = 0; i < p.sampled.size(); ++i) {
        EXPECT_EQ(p.sampled[i].cx, p2.sampled[i].cx) << m.name;
        seed_change = std::max(seed_change, std::abs(p.sampled[i].cx - p3.sampled[i].cx));
      }
      for (std::size_t k = 0; k < p.size(); ++k, ++entries) {
        // The largest gap between two of the entry's futures at its last step.
        double gap = 0;
        for (int a = 0; a < K; ++a)
          for (int b = 0; b < K; ++b) {
            const Box& ya = p.sample_of(k, a).back();
            const Box& yb = p.sample_of(k, b).back();
            gap = std::max(gap, std::hypot(ya.cx - yb.cx, ya.cy - yb.cy));
          }
        spread = std::min(spread, gap);
      }
    }
    EXPECT_GT(entries, 50) << m.name;
    EXPECT_GT(spread, 1e-3) << m.name << ": an entry whose futures are all alike";
    EXPECT_GT(seed_change, 1e-3) << m.name << ": another seed, the same futures";
  }

  // Track 1 alone: its first window (t0 = frame tau) draws as the offline model does.
  Video one = v;
  one.tracks.resize(1);
  const WindowSpec spec{tau, delta, 1};
  auto windows = make_windows(one.tracks, spec);
  windows.resize(1);
  const auto batch = make_batch(one.tracks, windows, spec);
  auto gen = make_generator(9);
  const auto reference = model->predict_samples(batch, delta, K, gen);  // [K, 1, delta, 4] pixels
  for (const bool reencode : {false, true}) {
    auto o = options(HistoryMode::Window);
    o.reencode_window = reencode;
    o.samples = K;
    o.sample_seed = 9;
    OnlinePredictor online(model, o);
    for (int f = 1; f < tau; ++f) online.step(frame_of(one, f, delta));
    const auto& p = online.step(frame_of(one, tau, delta));
    ASSERT_EQ(p.size(), 1u);
    for (int s = 0; s < K; ++s) EXPECT_LT(max_diff(p.sample_of(0, s), reference[s][0]), kTolerancePx) << s;
  }

  // A deterministic model draws none.
  auto o = options(HistoryMode::Window);
  o.samples = K;
  OnlinePredictor det(learned("xoe", 16, tau, delta), o);
  for (int f = 1; f <= 2 * tau; ++f) {
    const auto& p = det.step(frame_of(v, f, delta));
    EXPECT_EQ(p.samples, 0);
    EXPECT_TRUE(p.sampled.empty());
  }
}

TEST(OnlinePredictor, WaitModeGivesNothingBeforeTauFrames) {
  const int tau = 5, delta = 4;
  const Video v = make_video(12, delta, 18);
  auto model = learned("x", 8, tau, delta);
  for (HistoryMode mode : {HistoryMode::Streaming, HistoryMode::Window}) {
    OnlinePredictor online(model, options(mode));
    for (int f = 1; f <= 6; ++f) {
      const auto& p = online.step(frame_of(v, f, delta));
      // Tracks 1 (from frame 1) and 9 (from frame 2) reach tau frames at frames 5 and 6.
      EXPECT_EQ(p.size(), std::size_t(f >= 6 ? 2 : f == 5 ? 1 : 0)) << f;
    }
  }
}

TEST(OnlinePredictor, MissingOrMalformedInputsNameTheFrame) {
  const int tau = 5, delta = 4;
  const Video v = make_video(12, delta, 19);
  auto ok = frame_of(v, 3, delta);
  {
    OnlinePredictor xo(learned("xo", 8, tau, delta), options(HistoryMode::Streaming));
    auto f = ok;
    f.flow.clear();
    EXPECT_NE(input_error([&] { xo.step(f); }).find("frame 3: RNN-ED-XO reads the flow feature O"), std::string::npos);
    f = ok;
    f.flow.pop_back();
    EXPECT_NE(input_error([&] { xo.step(f); }).find("flow features for"), std::string::npos);
    f = ok;
    f.flow[0][7] = std::nanf("");
    EXPECT_NE(input_error([&] { xo.step(f); }).find("not finite"), std::string::npos);
    EXPECT_EQ(xo.live_tracks(), 0u) << "a rejected frame changes nothing";
  }
  {
    OnlinePredictor xe(learned("xe", 8, tau, delta), options(HistoryMode::Window));
    auto f = ok;
    f.planned_ego.clear();
    EXPECT_NE(input_error([&] { xe.step(f); }).find("frame 3: RNN-ED-XE reads the planned ego-motion E"), std::string::npos);
    f = ok;
    f.planned_ego.pop_back();
    EXPECT_NE(input_error([&] { xe.step(f); }).find("the planned ego-motion has 3 poses"), std::string::npos);
    xe.step(ok);
    EXPECT_NE(input_error([&] { xe.step(ok); }).find("frame 3: frame numbers must increase"), std::string::npos);
    auto dup = frame_of(v, 4, delta);
    dup.tracks[1].id = dup.tracks[0].id;
    EXPECT_NE(input_error([&] { xe.step(dup); }).find("frame 4: track id"), std::string::npos);
    auto bad = frame_of(v, 4, delta);
    bad.tracks[0].box.w = 0;
    EXPECT_NE(input_error([&] { xe.step(bad); }).find("non-positive size"), std::string::npos);
  }
  {
    OnlinePredictor conv(learned("conv1d", 8, 10, 10), options(HistoryMode::Streaming));
    auto f = frame_of(v, 1, 10);
    f.ego_pose.reset();
    EXPECT_NE(input_error([&] { conv.step(f); }).find("frame 1: Conv1D reads the past ego-motion"), std::string::npos);
  }
  EXPECT_NE(input_error([&] { OnlinePredictor(std::make_shared<LinearBaseline>(), OnlineOptions{}); }).find("image size"),
            std::string::npos);
  auto o = options(HistoryMode::Streaming);
  o.horizon = Horizon{7, delta};
  EXPECT_NE(input_error([&] { OnlinePredictor(learned("x", 8, tau, delta), o); })
                .find("RNN-ED-X: the model was trained on past 5 future 4, but the online predictor uses past 7 future 4"),
            std::string::npos);
  EXPECT_EQ(parse_history_mode("Window"), HistoryMode::Window);
  EXPECT_NE(input_error([] { parse_history_mode("both"); }).find("`history`: unknown history mode 'both'"), std::string::npos);
}

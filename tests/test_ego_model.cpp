// The future ego-motion predictor (models/ego_model.hpp): shapes, causality, the exact baselines,
// training on the simulator's drives, its checkpoint (and the refusal of the wrong kind), and the
// sources of E (models/ego_source.hpp) offline, online and on the command line.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <numbers>
#include <sstream>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/io.hpp"
#include "fvl/data/ego_windows.hpp"
#include "fvl/data/store.hpp"
#include "fvl/eval/ego_eval.hpp"
#include "fvl/models/ego_model.hpp"
#include "fvl/models/ego_source.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/rnn_ed.hpp"
#include "fvl/online/online_predictor.hpp"
#include "fvl/online/replay.hpp"
#include "fvl/sim/simulator.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/train/ego_train.hpp"
#include "support/test_support.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::input_error;
using test::run_cli;
using test::TempDir;

// Appended, not "'" + p.string() + "'": gcc 12 warns falsely (-Wstringop-overflow) on
// operator+(const char*, string&&) here.
EgoConfig ego_config(int hidden, int past, int future) {
  EgoConfig c;
  c.hidden = hidden;
  c.past = past;
  c.future = future;
  return c;
}

std::string q(const fs::path& p) { return test::quoted(p); }

// World poses of a car at speed v (m/frame, + a per frame) and yaw rate w (rad/frame), from p0.
std::vector<Pose2> drive(int frames, double v, double w, double a = 0, Pose2 p = {0.3, 5, -2}) {
  std::vector<Pose2> out{p};
  for (int k = 1; k < frames; ++k) {
    // The step in the car's frame, then into the world (as relative_motion inverts).
    const Rot2 r = Rot2::of(p.yaw);
    double dx, dz;
    r.apply(v, 0, dx, dz);
    p = {p.yaw + w, p.x + dx, p.z + dz};
    v += a;
    out.push_back(p);
  }
  return out;
}

// One video with one track over all its frames, carrying `poses` as the camera car's poses.
TrackSet video_of(const std::vector<Pose2>& poses, const std::string& name, Split split = Split::Train) {
  TrackSet set;
  VideoInfo info;
  info.name = name;
  info.width = 640;
  info.height = 480;
  info.split = split;
  set.videos.push_back(info);
  Track t;
  t.video = name;
  t.id = 1;
  t.width = 640;
  t.height = 480;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    t.frames.push_back(static_cast<int>(i) + 1);
    t.boxes.push_back({320.0 + i, 240, 40, 30});
    t.ego.push_back(poses[i]);
  }
  set.tracks.push_back(t);
  return set;
}

void append(TrackSet& into, const TrackSet& more) {
  into.videos.insert(into.videos.end(), more.videos.begin(), more.videos.end());
  into.tracks.insert(into.tracks.end(), more.tracks.begin(), more.tracks.end());
}

TEST(EgoModel, ShapesAndParameters) {
  EgoConfig c;
  c.hidden = 16;
  c.past = 6;
  c.future = 4;
  EgoModel m(c);
  std::int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  EXPECT_EQ(n, 14 * 16 * 16 + 24 * 16 + 3);  // the header's count
  const auto e = m.forward(torch::randn({5, 6, 3}));
  EXPECT_EQ(e.sizes(), (std::vector<std::int64_t>{5, 4, 3}));
  // Fewer poses (an online video warming up) still work; a wrong layout is an InputError.
  EXPECT_EQ(m.forward(torch::randn({2, 3, 3})).sizes(), (std::vector<std::int64_t>{2, 4, 3}));
  EXPECT_NE(input_error([&] { m.forward(torch::randn({2, 6, 4})); }), "");
  EXPECT_NE(input_error([&] { EgoModel bad(ego_config(8, 1, 4)); }), "");
}

TEST(EgoModel, BaselinesAreExactOnConstantMotion) {
  const WindowSpec spec{10, 10, 1};
  for (const auto& [v, w] : {std::pair{1.2, 0.0}, std::pair{0.8, 0.05}, std::pair{1.5, -0.12}, std::pair{0.0, 0.0}}) {
    const EgoWindows s = make_ego_windows(video_of(drive(40, v, w), "v"), spec);
    ASSERT_EQ(s.size(), 21);
    const auto cv = ConstantVelocityEgo().predict(s.past, 10);
    EXPECT_LT((cv - s.future).abs().max().item<double>(), 1e-4) << "v " << v << " w " << w;
    // The untrained model is the baseline (phi_out starts at zero).
    EgoModel m(ego_config(8, 10, 10));
    EXPECT_LT((m.forward(s.past) - cv).abs().max().item<double>(), 1e-5);
    const auto zero = ZeroEgo().predict(s.past, 10);
    if (v == 0.0)
      EXPECT_EQ(zero.abs().max().item<double>(), s.future.abs().max().item<double>());
    else
      EXPECT_GT((zero - s.future).abs().max().item<double>(), 1.0);
  }
  // And the truth is E exactly as the decoder reads it (make_batch's planned_ego).
  const TrackSet set = video_of(drive(25, 1.0, 0.04), "v");
  const auto windows = make_windows(set.tracks, spec);
  const WindowBatch b = make_batch(set.tracks, windows, spec);
  const EgoWindows s = make_ego_windows(set, spec);
  ASSERT_EQ(s.size(), b.size());
  EXPECT_TRUE(torch::allclose(s.future, b.planned_ego));
  EXPECT_TRUE(torch::allclose(s.past, b.past_ego));
}

TEST(EgoModel, IsCausal) {
  const WindowSpec spec{10, 10, 1};
  std::vector<Pose2> poses = drive(30, 1.0, 0.03, 0.02);
  const EgoWindows before = make_ego_windows(video_of(poses, "v"), spec);
  torch::manual_seed(3);
  EgoModel m(ego_config(16, 10, 10));
  {  // a trained model is not the baseline: perturb phi_out so the network's own output counts
    torch::NoGradGuard g;
    for (auto& p : m.parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  const int k = 5;  // the sample at t0 = frame index k + 9
  const auto p0 = m.forward(before.past.slice(0, k, k + 1));
  // Change a pose after t0: the target changes, the input and the prediction do not.
  poses[k + 12].x += 3;
  poses[k + 12].yaw += 0.2;
  const EgoWindows after = make_ego_windows(video_of(poses, "v"), spec);
  EXPECT_TRUE(torch::equal(after.past[k], before.past[k]));
  EXPECT_FALSE(torch::equal(after.future[k], before.future[k]));
  EXPECT_TRUE(torch::equal(m.forward(after.past.slice(0, k, k + 1)), p0));
  // The same through the box windows' predicted E.
  const TrackSet set = video_of(poses, "v");
  WindowBatch b = make_batch(set.tracks, make_windows(set.tracks, spec), spec);
  LearnedEgo learned(std::make_shared<EgoModel>(m));
  EXPECT_TRUE(torch::allclose(with_ego_source(b, EgoSource::Predicted, &learned, 10).planned_ego[k], p0[0]));
  // A past pose does change it (the test would pass for a constant otherwise).
  poses[k + 3].x += 0.5;
  const EgoWindows moved = make_ego_windows(video_of(poses, "v"), spec);
  EXPECT_FALSE(torch::allclose(m.forward(moved.past.slice(0, k, k + 1)), p0));
}

TEST(EgoModel, VideoPosesAndRuns) {
  TrackSet set = video_of(drive(30, 1.0, 0.0), "v");
  // A second track over frames 5..14 with the same poses, and a gap at frame 20 in the first.
  Track t2 = set.tracks[0];
  t2.id = 2;
  auto cut = [](Track& t, std::size_t b, std::size_t e) {
    t.frames = {t.frames.begin() + b, t.frames.begin() + e};
    t.boxes = {t.boxes.begin() + b, t.boxes.begin() + e};
    t.ego = {t.ego.begin() + b, t.ego.begin() + e};
  };
  cut(t2, 4, 14);
  Track& t1 = set.tracks[0];
  t1.frames.erase(t1.frames.begin() + 19);
  t1.boxes.erase(t1.boxes.begin() + 19);
  t1.ego.erase(t1.ego.begin() + 19);
  set.tracks.push_back(t2);
  // Runs of frames 1..19 and 21..30; 7 frames a sample: 13 and 4 of them.
  EXPECT_EQ(make_ego_windows(set, WindowSpec{4, 3, 1}).size(), 13 + 4);
  EXPECT_EQ(make_ego_windows(set, WindowSpec{4, 3, 2}).size(), 7 + 2);
  set.tracks[1].ego[3].x += 1;  // disagreeing camera poses
  const std::string e = input_error([&] { make_ego_windows(set, WindowSpec{4, 3, 1}); });
  EXPECT_NE(e.find("video v"), std::string::npos) << e;
  EXPECT_NE(e.find("frame 8"), std::string::npos) << e;
}

sim::SimSettings drives() {
  sim::SimSettings s;
  s.seed = 21;
  s.scenario.min_seconds = 8;
  s.scenario.max_seconds = 10;
  s.scenario.camera.width = 480;
  s.scenario.camera.height = 240;
  s.scenario.traffic_density = 3.0;  // poses are known where a vehicle is tracked: a busy world
  s.render = false;
  s.stats = false;
  return s;
}

TEST(EgoModel, LossScaleIsTheBaselinesError) {
  // A car that brakes and turns harder: the baseline errs in yaw and position.
  TrackSet set = video_of(drive(40, 1.5, 0.0, -0.03), "brake");
  std::vector<Pose2> turn = drive(20, 1.0, 0.0);
  for (const Pose2& p : drive(21, 1.0, 0.06, 0, turn.back())) turn.push_back(p);
  turn.erase(turn.begin() + 20);
  append(set, video_of(turn, "turn"));
  const EgoWindows s = make_ego_windows(set, WindowSpec{10, 10, 1});
  const auto scale = ego_loss_scale(s);
  ASSERT_EQ(scale.sizes(), (std::vector<int64_t>{3}));
  EXPECT_FLOAT_EQ(scale[1].item<float>(), scale[2].item<float>());
  // By definition the baseline's yaw and position errors, divided by it, have mean square 1 each:
  // the untrained model (the baseline) weighs yaw and position alike.
  const auto e = (model_inputs::normalise_ego(ConstantVelocityEgo().predict(s.past, 10)) -
                  model_inputs::normalise_ego(s.future)) / scale;
  EXPECT_NEAR(e.select(2, 0).square().mean().item<double>(), 1.0, 1e-4);
  EXPECT_NEAR(e.slice(2, 1, 3).square().sum(2).mean().item<double>(), 1.0, 1e-4);
  EXPECT_GT(scale[0].item<float>(), 1e-3);
  EXPECT_GT(scale[1].item<float>(), 1e-3);
  // Constant motion: the baseline is exact and the scale stays at its floor, not zero.
  const auto exact = ego_loss_scale(make_ego_windows(video_of(drive(40, 1.2, 0.02), "v"), WindowSpec{10, 10, 1}));
  EXPECT_FLOAT_EQ(exact[0].item<float>(), 1e-3f);
  EXPECT_FLOAT_EQ(exact[1].item<float>(), 1e-3f);
}

TEST(EgoModel, TrainingOnTheSimulatorBeatsZeroMotion) {
  const sim::SimSettings s = drives();
  TrackSet set;
  for (int i = 0; i < 12; ++i) {
    sim::VideoResult r = sim::produce_video(s, i, {});
    r.info.split = i < 10 ? Split::Train : Split::Test;
    set.videos.push_back(r.info);
    set.tracks.insert(set.tracks.end(), r.tracks.begin(), r.tracks.end());
  }
  EgoRunConfig c;
  c.data = "sim";
  c.model = EgoConfig{32, 10, 10};
  c.train.epochs = 6;
  c.train.seed = 2;
  const EgoTrainingData data = prepare_ego_training_data(set, c.model, c.train, "sim");
  ASSERT_GT(data.train.size(), 100);
  ASSERT_GT(data.val.size(), 0);
  TempDir dir("fvl-ego-train");
  const EgoRunResult r = train_ego_run(dir / "ego", c, data, {});
  ASSERT_EQ(r.history.size(), 6u);
  EXPECT_LT(r.history.back().train_loss, r.history.front().train_loss);
  EXPECT_TRUE(fs::exists(dir / "ego" / "best.pt"));
  EXPECT_TRUE(fs::exists(dir / "ego" / "loss.csv"));
  // On the held-out test videos: far better than standing still at 1 s.
  const EgoWindows test = make_ego_windows(set.subset(Split::Test), WindowSpec{10, 10, 1});
  ASSERT_GT(test.size(), 0);
  LearnedEgo model(r.best);
  ZeroEgo zero;
  const EgoEvalTable t = evaluate_ego({{"", {&model}}, {"", {&zero}}}, test, "sim test");
  ASSERT_EQ(t.steps, (std::vector<int>{5, 10}));
  EXPECT_LT(t.rows[0].at[1].pos_mean_m, 0.5 * t.rows[1].at[1].pos_mean_m) << t.format_text();
  // A folder holding a run is refused without overwrite.
  EXPECT_NE(input_error([&] { train_ego_run(dir / "ego", c, data, {}); }).find("already holds"), std::string::npos);

  // The box models' loop: a run stopped after 2 epochs and resumed ends where the whole run ends,
  // bit for bit (weights of best.pt and last.pt, the loss curve but for its seconds).
  RunControl first;
  first.stop_after = 2;
  EXPECT_EQ(train_ego_run(dir / "split", c, data, first).history.size(), 2u);
  torch::manual_seed(12345);  // whatever the process did in between
  RunControl again;
  again.resume = true;
  const EgoRunResult resumed = train_ego_run(dir / "split", c, data, again);
  EXPECT_EQ(resumed.resumed_from, 2);
  ASSERT_EQ(resumed.history.size(), 6u);
  EXPECT_EQ(resumed.best_epoch, r.best_epoch);
  for (const char* f : {"best.pt", "last.pt"}) {
    const CheckpointFile a = read_checkpoint(dir / "ego" / f), b = read_checkpoint(dir / "split" / f);
    ASSERT_EQ(a.parameters.size(), b.parameters.size()) << f;
    for (std::size_t i = 0; i < a.parameters.size(); ++i)
      EXPECT_TRUE(torch::equal(a.parameters[i].second, b.parameters[i].second)) << f << " " << a.parameters[i].first;
  }
  const auto without_seconds = [](const std::string& csv) {
    std::string out;
    std::istringstream in(csv);
    for (std::string line; std::getline(in, line);) out += line.substr(0, line.rfind(',')) + "\n";
    return out;
  };
  EXPECT_EQ(without_seconds(read_file(dir / "ego" / "loss.csv")), without_seconds(read_file(dir / "split" / "loss.csv")));
  // last.pt resumes, best.pt is a model: both load as the ego-motion predictor.
  EXPECT_EQ(load_ego_model(dir / "split" / "last.pt")->config().hidden, c.model.hidden);
  EXPECT_TRUE(is_ego_checkpoint(dir / "split"));
  // A resumed run keeps its settings.
  EgoRunConfig other = c;
  other.train.lr = 0.5;
  EXPECT_NE(input_error([&] { train_ego_run(dir / "split", other, data, again); }).find("keeps its settings"),
            std::string::npos);
  other = c;
  other.train.epochs = 4;
  EXPECT_NE(input_error([&] { train_ego_run(dir / "split", other, data, again); }).find("has done 6 epochs already"),
            std::string::npos);
}

TEST(EgoModel, CheckpointRoundTripAndWrongKind) {
  TempDir dir("fvl-ego-ck");
  torch::manual_seed(4);
  EgoModel m(ego_config(12, 10, 10));
  {
    torch::NoGradGuard g;
    for (auto& p : m.parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  save_ego_model(dir / "ego.pt", m, {{"epoch", 3}});
  EXPECT_TRUE(is_ego_checkpoint(dir / "ego.pt"));
  const auto back = load_ego_model(dir / "ego.pt");
  EXPECT_EQ(back->config().hidden, 12);
  const auto x = torch::randn({3, 10, 3});
  EXPECT_TRUE(torch::equal(back->forward(x), m.forward(x)));
  // An ego checkpoint where a box model is expected, and the other way.
  std::string e = input_error([&] { load_model(dir / "ego.pt"); });
  EXPECT_NE(e.find("ego-motion predictor"), std::string::npos) << e;
  EXPECT_NE(e.find("ego.pt"), std::string::npos) << e;
  e = input_error([&] { load_predictor(dir / "ego.pt"); });
  EXPECT_NE(e.find("not a box model"), std::string::npos) << e;
  ModelConfig bc;
  bc.variant = Variant::XE;
  bc.hidden = 8;
  write_checkpoint(dir / "xe.pt", {{"kind", "model"}}, *make_model(bc));
  EXPECT_FALSE(is_ego_checkpoint(dir / "xe.pt"));
  e = input_error([&] { load_ego_model(dir / "xe.pt"); });
  EXPECT_NE(e.find("RNN-ED-XE hidden 8, a box model"), std::string::npos) << e;
  EXPECT_NE(e.find("xe.pt"), std::string::npos) << e;
}

TEST(EgoSource, ParsingAndBatches) {
  EXPECT_EQ(parse_ego_source("Predicted"), EgoSource::Predicted);
  EXPECT_EQ(parse_ego_source("none"), EgoSource::None);
  EXPECT_EQ(parse_ego_source("planned"), EgoSource::Planned);
  const std::string e = input_error([] { parse_ego_source("oracle"); });
  EXPECT_NE(e.find("`ego`"), std::string::npos) << e;
  EXPECT_NE(e.find("oracle"), std::string::npos) << e;

  const WindowSpec spec{10, 10, 1};
  const TrackSet set = video_of(drive(40, 1.0, 0.02, 0.03), "v");  // accelerating: CV is not exact
  const WindowBatch b = make_batch(set.tracks, make_windows(set.tracks, spec), spec);
  ConstantVelocityEgo cv;
  const WindowBatch none = with_ego_source(b, EgoSource::None, nullptr, 10);
  EXPECT_EQ(none.planned_ego.abs().max().item<double>(), 0.0);
  EXPECT_TRUE(torch::equal(none.past_boxes, b.past_boxes));
  const WindowBatch pred = with_ego_source(b, EgoSource::Predicted, &cv, 10);
  EXPECT_GT((pred.planned_ego - b.planned_ego).abs().max().item<double>(), 0.1);
  EXPECT_TRUE(torch::equal(with_ego_source(b, EgoSource::Planned, &cv, 10).planned_ego, b.planned_ego));
  EXPECT_NE(input_error([&] { with_ego_source(b, EgoSource::Predicted, nullptr, 10); }).find("`ego_model=FILE`"),
            std::string::npos);
  WindowBatch no_poses = b;
  no_poses.planned_ego = no_poses.past_ego = torch::Tensor();
  EXPECT_NE(input_error([&] { with_ego_source(no_poses, EgoSource::Predicted, &cv, 10); }).find("no ego poses"),
            std::string::npos);
  EXPECT_TRUE(with_ego_source(no_poses, EgoSource::None, nullptr, 10).planned_ego.defined());

  // A predictor fed another E: its name says so, and it predicts what the inner one does on that E.
  ModelConfig c;
  c.variant = Variant::XE;
  c.hidden = 8;
  torch::manual_seed(1);
  auto xe = std::make_shared<LearnedPredictor>(make_model(c));
  auto ego = std::make_shared<ConstantVelocityEgo>();
  const auto sourced = with_ego_source(xe, EgoSource::Predicted, ego);
  EXPECT_EQ(sourced->name(), "RNN-ED-XE pred-E");
  EXPECT_EQ(with_ego_source(xe, EgoSource::None, ego)->name(), "RNN-ED-XE no-E");
  EXPECT_TRUE(torch::equal(sourced->predict(b, 10), xe->predict(pred, 10)));
  EXPECT_FALSE(torch::equal(sourced->predict(b, 10), xe->predict(b, 10)));
  // Models without E are left alone.
  c.variant = Variant::X;
  auto x = std::make_shared<LearnedPredictor>(make_model(c));
  EXPECT_EQ(with_ego_source(x, EgoSource::Predicted, ego).get(), x.get());
}

TEST(EgoSource, OnlinePredictorUsesItsOwnPoses) {
  ModelConfig c;
  c.variant = Variant::XE;
  c.hidden = 8;
  torch::manual_seed(2);
  auto xe = std::make_shared<LearnedPredictor>(make_model(c));
  const std::vector<Pose2> poses = drive(30, 1.0, 0.03, 0.02);
  auto ego = std::make_shared<ConstantVelocityEgo>();
  OnlineOptions planned, predicted, none;
  planned.width = predicted.width = none.width = 640;
  planned.height = predicted.height = none.height = 480;
  predicted.ego = EgoSource::Predicted;
  predicted.ego_model = ego;
  none.ego = EgoSource::None;
  OnlinePredictor a(xe, planned), p(xe, predicted), n(xe, none), z(xe, planned);
  EXPECT_EQ(a.ego_label(), "planned E");
  EXPECT_EQ(p.ego_label(), "predicted E");
  EXPECT_EQ(n.ego_label(), "no E");
  EXPECT_TRUE(p.needs_ego_pose());
  EXPECT_FALSE(p.needs_planned_ego());
  EXPECT_FALSE(n.needs_planned_ego());
  int compared = 0;
  for (int k = 0; k < 25; ++k) {
    OnlineFrame f;
    f.number = k + 1;
    f.tracks = {{7, {300.0 + 2 * k, 200, 40 + 0.5 * k, 30}}};
    f.ego_pose = poses[k];
    // What the predictor should compute from the poses up to k: CV over the last tau.
    const int first = std::max(0, k - 9);
    std::vector<Pose2> past(poses.begin() + first, poses.begin() + k + 1);
    auto pe = torch::empty({1, static_cast<std::int64_t>(past.size()), 3});
    float* d = pe.data_ptr<float>();
    for (const Pose2& q : past_ego_motion(past)) *d++ = float(q.yaw), *d++ = float(q.x), *d++ = float(q.z);
    const auto e = ego->predict(pe, 10).to(torch::kFloat64).contiguous();
    OnlineFrame with_plan = f;
    OnlineFrame zeros = f;
    for (int i = 0; i < 10; ++i) {
      with_plan.planned_ego.push_back({e[0][i][0].item<double>(), e[0][i][1].item<double>(), e[0][i][2].item<double>()});
      zeros.planned_ego.push_back({});
    }
    // The true plan (the future poses) would differ: the predictor must not read it.
    f.planned_ego = planned_ego_at(poses, k, 10);
    const auto& ra = a.step(with_plan);
    const auto& rp = p.step(f);
    const auto& rn = n.step(f);
    const auto& rz = z.step(zeros);
    ASSERT_EQ(ra.size(), rp.size());
    ASSERT_EQ(rn.size(), rz.size());
    for (std::size_t i = 0; i < ra.boxes.size(); ++i) {
      EXPECT_NEAR(ra.boxes[i].cx, rp.boxes[i].cx, 1e-3);
      EXPECT_NEAR(ra.boxes[i].h, rp.boxes[i].h, 1e-3);
      EXPECT_EQ(rn.boxes[i].cx, rz.boxes[i].cx);
      ++compared;
    }
  }
  EXPECT_GT(compared, 100);
  OnlineFrame f;
  f.number = 100;
  f.tracks = {{1, {300, 200, 40, 30}}};
  const std::string e = input_error([&] { p.step(f); });
  EXPECT_NE(e.find("frame 100"), std::string::npos) << e;
  EXPECT_NE(e.find("pose"), std::string::npos) << e;
  EXPECT_NE(input_error([&] { OnlineOptions o = predicted; o.ego_model = nullptr; OnlinePredictor bad(xe, o); }), "");
}

// Simulated drives in a track store, for the command line.
fs::path drive_store(const TempDir& dir) {
  TrackSet set;
  int i = 0;
  for (double w : {0.0, 0.04, -0.05, 0.02, -0.01, 0.06}) {
    append(set, video_of(drive(50, 0.8 + 0.1 * i, w, i % 2 ? 0.01 : -0.01), fmt::format("train{}", i)));
    ++i;
  }
  append(set, video_of(drive(50, 1.0, 0.03, 0.01), "test0", Split::Test));
  append(set, video_of(drive(50, 1.2, -0.02, -0.01), "test1", Split::Test));
  write_track_store(dir / "store", set);
  return dir / "store";
}

TEST(EgoCli, TrainEvalAndSources) {
  TempDir dir("fvl-ego-cli");
  const fs::path store = drive_store(dir);
  auto r = run_cli("train --data " + q(store) + " --model ego --hidden 8 --epochs 2 --seed 1 --out " + q(dir / "ego"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("one per video time step"), std::string::npos) << r.output;
  EXPECT_TRUE(is_ego_checkpoint(dir / "ego"));
  // Resumed and extended by a third epoch, like a box model's run.
  r = run_cli("train --resume --epochs 3 --out " + q(dir / "ego"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("resumed after epoch 2"), std::string::npos) << r.output;
  EXPECT_EQ(read_checkpoint_header(dir / "ego" / "last.pt").at("epoch"), 3);
  r = run_cli("train --resume --epochs 3 --hidden 16 --out " + q(dir / "ego"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("keeps its settings"), std::string::npos) << r.output;

  // XE trained on predicted E, evaluated on planned, predicted and none.
  const std::string common = " --hidden 8 --epochs 1 --batch 16 --seed 1";
  r = run_cli("train --data " + q(store) + " --model xe --ego predicted --ego-model " + q(dir / "ego") + common +
              " --out " + q(dir / "runs" / "xe"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("future ego-motion E: predicted"), std::string::npos) << r.output;
  r = run_cli("train --data " + q(store) + " --model xe --ego predicted" + common + " --out " + q(dir / "runs" / "bad"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--ego-model"), std::string::npos) << r.output;
  r = run_cli("eval --data " + q(store) + " --models linear,xe --checkpoints " + q(dir / "runs") +
              " --ego planned,predicted,none --ego-model " + q(dir / "ego") + " --json " + q(dir / "eval.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* row : {"RNN-ED-XE ", "RNN-ED-XE pred-E", "RNN-ED-XE no-E", "Ego-GRU", "ConstVel", "Zero",
                          "position +0.5 s", "position +1.0 s"})
    EXPECT_NE(r.output.find(row), std::string::npos) << row << "\n" << r.output;
  // Constant velocity as the predictor: nothing to load, in training and evaluation alike; its
  // table has it once, beside zero motion.
  r = run_cli("train --data " + q(store) + " --model xe --ego predicted --ego-model constvel" + common + " --out " +
              q(dir / "cv" / "xe"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("future ego-motion E: predicted"), std::string::npos) << r.output;
  r = run_cli("eval --data " + q(store) + " --models xe --checkpoints " + q(dir / "cv") +
              " --ego planned,predicted --ego-model constvel");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-XE pred-E"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("pred-E: ConstVel"), std::string::npos) << r.output;
  const auto table = r.output.substr(r.output.find("Future ego-motion E on"));
  EXPECT_NE(table.find("\nConstVel "), std::string::npos) << table;
  EXPECT_EQ(table.find("\nConstVel ", table.find("\nConstVel ") + 1), std::string::npos) << table;
  EXPECT_NE(table.find("\nZero "), std::string::npos) << table;

  // The wrong kinds, by name.
  r = run_cli("eval --data " + q(store) + " --models xe --checkpoint xe=" + q(dir / "ego"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("ego-motion predictor"), std::string::npos) << r.output;
  r = run_cli("eval --data " + q(store) + " --ego-model " + q(dir / "runs" / "xe"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("a box model"), std::string::npos) << r.output;
  r = run_cli("eval --data " + q(store) + " --ego guessed");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("guessed"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace fvl

// Causality of every input: a window ending at t0 may use frames up to t0 only (data/track.hpp);
// only the planned ego-motion E comes from the future. For each feature source the video
// is cut, or changed, after t0, and every input of every window ending at or before t0 must stay
// bit-identical:
//   - the simulator's true features (tracks_of a video cut after t0);
//   - extraction from rendered frames (frames, detections and odometry changed after t0): SORT,
//     gap filling, DIS flow and visual odometry, the past ego-motion Conv1D reads included;
//   - visual odometry alone (the poses of the first t0 frames);
//   - the live pipeline (pipeline/perception.hpp: the detector's boxes, SORT with back-filling and
//     gap filling, DIS flow and O_t, visual odometry), frame by frame, on frames cut after t0;
//   - the online replay of a store (OnlineFrames and the predictions of every model that does not
//     read the plan: X, XO and Conv1D, whose past ego-motion is causal), tracks with a gap that
//     the tracker filled only after t0 included.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <sstream>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <torch/torch.h>

#include "fvl/core/io.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/window.hpp"
#include "fvl/models/model.hpp"
#include "fvl/online/online_predictor.hpp"
#include "fvl/online/replay.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/pipeline/extract.hpp"
#include "fvl/pipeline/perception.hpp"
#include "fvl/perception/track_builder.hpp"
#include "fvl/perception/visual_odometry.hpp"
#include "fvl/sim/simulator.hpp"
#include "support/test_support.hpp"

using namespace fvl;
namespace fs = std::filesystem;

namespace {

constexpr int kT0 = 22;  // the cut: frames 1 .. kT0 are kept (1-based, as the simulator numbers them)
const WindowSpec kSpec{10, 10, 1};

sim::SimSettings small_world() {
  sim::SimSettings s;
  s.seed = 5;
  s.scenario.min_seconds = s.scenario.max_seconds = 4.5;  // 45 frames
  s.scenario.camera.width = 480;
  s.scenario.camera.height = 240;
  s.scenario.traffic_density = 2.0;
  s.stats = false;
  return s;
}

std::string same_tensor(const torch::Tensor& a, const torch::Tensor& b) {
  if (a.defined() != b.defined()) return "defined in one run only";
  if (!a.defined()) return "";
  if (a.sizes() != b.sizes()) return "shapes differ";
  if (!torch::equal(a, b)) return fmt::format("differ by up to {}", (a - b).abs().max().item<double>());
  return "";
}

struct WindowKey {
  int id, t0;
  bool operator<(const WindowKey& o) const { return std::tie(id, t0) < std::tie(o.id, o.t0); }
};

// Every window of `tracks` whose last observed frame is at most `t0`, by (track id, t0).
std::map<WindowKey, WindowBatch> windows_up_to(const std::vector<Track>& tracks, int t0) {
  std::map<WindowKey, WindowBatch> out;
  const auto windows = make_windows(tracks, kSpec);
  for (const Window& w : windows) {
    const Track& t = tracks[static_cast<std::size_t>(w.track)];
    const int end = t.frames[static_cast<std::size_t>(w.start + kSpec.past - 1)];
    if (end > t0) continue;
    out[{t.id, end}] = make_batch(tracks, std::span<const Window>(&w, 1), kSpec);
  }
  return out;
}

// The frame where the most windows of `tracks` end: the cut that tests the most (and the strictest
// inputs, O_{t0} and the pose at t0, of many windows at once).
int busiest_t0(const std::vector<Track>& tracks) {
  std::map<int, int> ends;
  for (const auto& [key, w] : windows_up_to(tracks, 1 << 30)) ++ends[key.t0];
  if (ends.empty()) return 0;
  return std::max_element(ends.begin(), ends.end(), [](const auto& a, const auto& b) { return a.second < b.second; })
      ->first;
}

// The inputs of the windows of `reference` ending at or before t0 against those of `other`:
// past boxes X, flow O and the past ego-motion (Conv1D's) bit for bit. planned_ego is the plan:
// allowed to differ. Returns the number of windows compared.
int expect_same_inputs(const std::vector<Track>& reference, const std::vector<Track>& other, int t0,
                       bool other_has_future = true) {
  const auto a = windows_up_to(reference, t0);
  std::map<WindowKey, WindowBatch> b;
  if (other_has_future) {
    b = windows_up_to(other, t0);
  } else {
    // A cut run has no future: give each of its tracks the reference's frames after t0 (targets and
    // plans only; the inputs compared are all at or before t0).
    std::vector<Track> spliced = other;
    for (Track& t : spliced) {
      const auto ref = std::find_if(reference.begin(), reference.end(), [&](const Track& r) { return r.id == t.id; });
      if (ref == reference.end()) continue;
      for (std::size_t i = 0; i < ref->size(); ++i) {
        if (ref->frames[i] <= t0 || ref->frames[i] <= t.frames.back()) continue;
        t.frames.push_back(ref->frames[i]);
        t.boxes.push_back(ref->boxes[i]);
        if (t.has_flow()) t.flow.push_back(ref->flow[i]);
        if (t.has_ego()) t.ego.push_back(ref->ego[i]);
        if (!t.interpolated.empty() || !ref->interpolated.empty()) {
          t.interpolated.resize(t.frames.size() - 1, 0);
          t.interpolated.push_back(ref->is_interpolated(i));
        }
      }
    }
    b = windows_up_to(spliced, t0);
  }
  int compared = 0, at_t0 = 0;
  for (const auto& [key, wa] : a) {
    const auto it = b.find(key);
    if (it == b.end()) {
      ADD_FAILURE() << "track " << key.id << ": the window ending at frame " << key.t0 << " is missing after the cut";
      continue;
    }
    const WindowBatch& wb = it->second;
    EXPECT_EQ(same_tensor(wa.past_boxes, wb.past_boxes), "") << "X, track " << key.id << " t0 " << key.t0;
    EXPECT_EQ(same_tensor(wa.past_flow, wb.past_flow), "") << "O, track " << key.id << " t0 " << key.t0;
    EXPECT_EQ(same_tensor(wa.past_ego, wb.past_ego), "") << "past ego, track " << key.id << " t0 " << key.t0;
    ++compared;
    at_t0 += key.t0 == t0;
  }
  EXPECT_GT(at_t0, 0) << "no window ends exactly at the cut (frame " << t0 << "): the strictest case is untested";
  return compared;
}

// A rendered video of the small world with at least a few windows ending at or before kT0.
struct RenderedVideo {
  sim::SimSettings settings;
  int index = 0;
  fs::path dir;
};

RenderedVideo render_one(const fs::path& root) {
  RenderedVideo v{small_world(), 0, {}};
  for (v.index = 0; v.index < 8; ++v.index) {
    v.dir = root / sim::video_name(v.index);
    const sim::VideoResult r = sim::produce_video(v.settings, v.index, v.dir);
    if (windows_up_to(r.tracks, kT0).size() >= 3) return v;
    fs::remove_all(v.dir);
  }
  ADD_FAILURE() << "no video of the small world has windows ending by frame " << kT0;
  return v;
}

// Copies the video folder with every frame after t0 replaced by a different image (mirrored),
// every detection after t0 moved by 3 px, and the odometry after t0 changed.
void change_after_t0(const fs::path& from, const fs::path& to, int t0) {
  fs::create_directories(to / "frames");
  for (const auto& e : fs::directory_iterator(from / "frames")) {
    const int frame = std::stoi(e.path().stem().string());
    if (frame <= t0) {
      fs::copy_file(e.path(), to / "frames" / e.path().filename());
    } else {
      cv::Mat img = cv::imread(e.path().string(), cv::IMREAD_UNCHANGED), flipped;
      cv::flip(img, flipped, 1);
      cv::imwrite((to / "frames" / e.path().filename()).string(), flipped);
    }
  }
  // Lines of frames up to t0 stay byte for byte; later boxes move 3 px right.
  std::istringstream lines(read_file(from / "detections.txt"));
  std::string det, row;
  while (std::getline(lines, row)) {
    const int frame = std::stoi(row.substr(0, row.find(',')));
    if (frame <= t0) {
      det += row + "\n";
      continue;
    }
    std::vector<std::string> f;
    std::istringstream cells(row);
    for (std::string c; std::getline(cells, c, ',');) f.push_back(c);
    f.at(2) = fmt::format("{:.3f}", std::stod(f.at(2)) + 3);
    for (std::size_t k = 0; k < f.size(); ++k) det += (k ? "," : "") + f[k];
    det += "\n";
  }
  test::write_text(to / "detections.txt", det);
  std::istringstream odo(read_file(from / "odometry.txt"));
  std::string line, out;
  int frame = 0;
  while (std::getline(odo, line)) {
    if (line.empty() || line[0] == '#') {
      out += line + "\n";
      continue;
    }
    if (++frame <= t0) {
      out += line + "\n";
      continue;
    }
    std::istringstream nums(line);
    std::vector<double> m(12);
    for (double& x : m) nums >> x;
    m[11] += 0.4 * (frame - t0);  // the car "drives" further after the cut
    for (int k = 0; k < 12; ++k) out += fmt::format("{}{:.9g}", k ? " " : "", m[static_cast<std::size_t>(k)]);
    out += "\n";
  }
  test::write_text(to / "odometry.txt", out);
  fs::copy_file(from / "camera.json", to / "camera.json");
}

}  // namespace

TEST(Causality, SimulatorTruthCutAfterT0) {
  const sim::SimSettings s = small_world();
  int compared = 0;
  for (int index = 0; index < 4; ++index) {
    const sim::SimulatedVideo video = sim::simulate_video(s.scenario, s.seed, index);
    const auto full = sim::tracks_of(video, s);
    const int t0 = busiest_t0(full);
    if (t0 == 0) continue;
    sim::SimulatedVideo cut = video;
    cut.frames.resize(static_cast<std::size_t>(t0));  // frames 1 .. t0
    const auto part = sim::tracks_of(cut, s);
    compared += expect_same_inputs(full, part, t0, false);
  }
  EXPECT_GT(compared, 10) << "too few windows to say anything";
}

TEST(Causality, ExtractionFromFramesChangedAfterT0) {
  test::TempDir dir("fvl-causal");
  const RenderedVideo v = render_one(dir.path());
  perception::ExtractOptions options;
  options.ego = perception::EgoSource::Vo;  // VO with the odometry's step lengths as the scale
  auto extract = [&](const fs::path& d) {
    perception::VideoInput in{"v", d / "frames", d / "detections.txt", d / "odometry.txt", d / "camera.json",
                              std::nullopt};
    return pipeline::extract_video(in, options).tracks;
  };
  const auto full = extract(v.dir);
  bool any_flow = false, any_ego = false;
  for (const Track& t : full) any_flow = any_flow || t.has_flow(), any_ego = any_ego || t.has_ego();
  ASSERT_TRUE(any_flow && any_ego);
  const int t0 = busiest_t0(full);
  ASSERT_GT(t0, 0);
  change_after_t0(v.dir, dir / "changed", t0);
  const auto changed = extract(dir / "changed");
  EXPECT_GE(expect_same_inputs(full, changed, t0), 3);
  // Frames changed after t0 do change what comes after it: the test can tell.
  int differs = 0;
  for (const auto& [key, w] : windows_up_to(full, t0 + 10)) {
    if (key.t0 <= t0 + 1) continue;
    const auto other = windows_up_to(changed, t0 + 10);
    const auto it = other.find(key);
    differs += it == other.end() || !torch::equal(w.past_flow, it->second.past_flow);
  }
  EXPECT_GT(differs, 0) << "changing the frames after t0 changed no later window: the check is blind";
}

TEST(Causality, VisualOdometryPosesUpToT0) {
  test::TempDir dir("fvl-causal-vo");
  const RenderedVideo v = render_one(dir.path());
  const perception::CameraInfo cam = perception::read_camera(v.dir / "camera.json", v.settings.scenario.camera.width,
                                                             v.settings.scenario.camera.height);
  const perception::FrameList frames = perception::list_frames(v.dir / "frames");
  perception::VisualOdometry all(cam.camera), part(cam.camera);
  for (std::size_t i = 0; i < frames.files.size(); ++i) {
    const cv::Mat img = cv::imread(frames.files[i].string());
    all.add_frame(img);
    if (frames.numbers[i] <= kT0) part.add_frame(img);
  }
  const auto a = all.ground_poses(), b = part.ground_poses();
  ASSERT_EQ(b.size(), static_cast<std::size_t>(kT0));
  for (std::size_t i = 0; i < b.size(); ++i) {
    EXPECT_EQ(a[i].yaw, b[i].yaw) << "frame " << i + 1;
    EXPECT_EQ(a[i].x, b[i].x) << "frame " << i + 1;
    EXPECT_EQ(a[i].z, b[i].z) << "frame " << i + 1;
  }
}

TEST(Causality, LivePipelineOnFramesCutAfterT0) {
  // What the live pipeline delivers at each frame up to t0 must not change when the frames after
  // t0 do not exist yet: the car's view. Boxes filled in a gap that ends after t0 come after t0.
  test::TempDir dir("fvl-causal-live");
  const RenderedVideo v = render_one(dir.path());
  perception::VideoInput full{"v", v.dir / "frames", v.dir / "detections.txt", std::nullopt, v.dir / "camera.json",
                              std::nullopt};
  pipeline::PerceptionOptions o;
  o.extract.ego = perception::EgoSource::Vo;
  o.keep_tracks = false;
  const auto all = [&](const perception::VideoInput& in) {
    pipeline::LivePerception live(in, o);
    std::vector<pipeline::Perceived> out;
    while (auto p = live.next()) out.push_back(std::move(*p));
    return out;
  };
  const auto a = all(full);
  ASSERT_GT(static_cast<int>(a.size()), kT0);
  fs::create_directories(dir / "cut" / "frames");
  for (const auto& e : fs::directory_iterator(v.dir / "frames"))
    if (std::stoi(e.path().stem().string()) <= kT0) fs::copy_file(e.path(), dir / "cut" / "frames" / e.path().filename());
  std::istringstream lines(read_file(v.dir / "detections.txt"));
  std::string cut_det;
  for (std::string row; std::getline(lines, row);)
    if (std::stoi(row.substr(0, row.find(','))) <= kT0) cut_det += row + "\n";
  test::write_text(dir / "cut" / "detections.txt", cut_det);
  perception::VideoInput cut = full;
  cut.frames = dir / "cut" / "frames";
  cut.detections = dir / "cut" / "detections.txt";
  const auto b = all(cut);
  ASSERT_EQ(static_cast<int>(b.size()), kT0);
  int boxes = 0;
  for (int i = 0; i < kT0; ++i) {
    const pipeline::Perceived &pa = a[static_cast<std::size_t>(i)], &pb = b[static_cast<std::size_t>(i)];
    ASSERT_EQ(pa.frame.number, pb.frame.number);
    ASSERT_EQ(pa.tracks.size(), pb.tracks.size()) << "frame " << pa.frame.number;
    for (std::size_t k = 0; k < pa.tracks.size(); ++k) {
      const auto &ta = pa.tracks[k], &tb = pb.tracks[k];
      EXPECT_EQ(ta.id, tb.id);
      EXPECT_TRUE(ta.box == tb.box) << "frame " << pa.frame.number;
      EXPECT_EQ(ta.filled, tb.filled) << "frame " << pa.frame.number;
      ASSERT_TRUE(ta.flow && tb.flow);
      EXPECT_TRUE(*ta.flow == *tb.flow) << "O, frame " << pa.frame.number;
      EXPECT_EQ(ta.filled_flow, tb.filled_flow) << "frame " << pa.frame.number;
      ++boxes;
    }
    ASSERT_TRUE(pa.pose && pb.pose);
    EXPECT_EQ(pa.pose->x, pb.pose->x) << "frame " << pa.frame.number;
    EXPECT_EQ(pa.pose->z, pb.pose->z) << "frame " << pa.frame.number;
    EXPECT_EQ(pa.pose->yaw, pb.pose->yaw) << "frame " << pa.frame.number;
  }
  EXPECT_GT(boxes, 20);
}

TEST(Causality, OnlineReplayOfAStoreCutAfterT0) {
  const sim::SimSettings s = small_world();
  const sim::SimulatedVideo video = sim::simulate_video(s.scenario, s.seed, 1);
  auto full = sim::tracks_of(video, s);
  // Tracks missed at frames kT0 - 1 and kT0 and seen again at kT0 + 1, their gap filled then (as
  // perception::TrackBuilder fills it): in the store, boxes interpolated with a box of frame
  // kT0 + 1. The cut video, at kT0, has not seen that frame: no box of the gap.
  int gapped = 0;
  for (Track& t : full) {
    const auto at = std::find(t.frames.begin(), t.frames.end(), kT0 - 2);
    const std::size_t i = static_cast<std::size_t>(at - t.frames.begin());
    if (at == t.frames.end() || i + 3 >= t.size() || t.frames[i + 3] != kT0 + 1) continue;
    t.interpolated.assign(t.size(), 0);
    for (std::size_t g : {i + 1, i + 2}) {
      t.boxes[g] = perception::interpolate_box(t.boxes[i], t.boxes[i + 3], double(g - i) / 3);
      t.interpolated[g] = 1;
    }
    ++gapped;
  }
  ASSERT_GT(gapped, 0) << "no track runs through frame " << kT0 + 1;
  std::vector<Track> cut;
  for (Track t : full) {
    std::size_t keep = 0;
    while (keep < t.size() && t.frames[keep] <= kT0 && !t.is_interpolated(keep)) ++keep;
    if (keep == 0) continue;
    t.frames.resize(keep), t.boxes.resize(keep), t.flow.resize(keep), t.ego.resize(keep);
    t.interpolated.clear();
    cut.push_back(std::move(t));
  }
  auto pointers = [](const std::vector<Track>& v) {
    std::vector<const Track*> p;
    for (const Track& t : v) p.push_back(&t);
    return p;
  };
  torch::manual_seed(3);
  std::vector<std::shared_ptr<Predictor>> models;
  for (const char* name : {"x", "xo", "xoe", "conv1d"}) {
    ModelConfig m = ModelConfig::from_cli_name(name, 16, 10, 10);
    models.push_back(std::make_shared<LearnedPredictor>(make_model(m)));
  }
  int predictions = 0;
  for (const auto& model : models) {
    for (HistoryMode mode : {HistoryMode::Window, HistoryMode::Streaming}) {
      OnlineOptions o;
      o.width = s.scenario.camera.width;
      o.height = s.scenario.camera.height;
      o.history = mode;
      o.warm_up = WarmUp::Early;
      const auto [first, last] = frame_range(pointers(full));
      VideoReplay ra(pointers(full), video_poses(full, first, last), first, last, 10);
      VideoReplay rb(pointers(cut), video_poses(cut, first, kT0), first, kT0, 10);
      o.max_gap = ra.max_gap();
      OnlinePredictor pa(model, o), pb(model, o);
      while (true) {
        const auto fa = ra.next();
        const auto fb = rb.next();
        if (!fb) break;
        ASSERT_TRUE(fa);
        ASSERT_EQ(fa->number, fb->number);
        ASSERT_EQ(fa->tracks.size(), fb->tracks.size()) << "frame " << fa->number;
        for (std::size_t k = 0; k < fa->tracks.size(); ++k) {
          EXPECT_EQ(fa->tracks[k].id, fb->tracks[k].id);
          EXPECT_TRUE(fa->tracks[k].box == fb->tracks[k].box) << "frame " << fa->number;
          EXPECT_TRUE(fa->flow[k] == fb->flow[k]) << "O, frame " << fa->number;
        }
        if (!fa->tracks.empty()) {
          ASSERT_TRUE(fa->ego_pose && fb->ego_pose);
          EXPECT_EQ(fa->ego_pose->x, fb->ego_pose->x) << "frame " << fa->number;
          EXPECT_EQ(fa->ego_pose->z, fb->ego_pose->z) << "frame " << fa->number;
          EXPECT_EQ(fa->ego_pose->yaw, fb->ego_pose->yaw) << "frame " << fa->number;
        }
        const OnlinePredictions& a = pa.step(*fa);
        const OnlinePredictions& b = pb.step(*fb);
        if (model->uses_planned_ego()) continue;  // the plan comes from the future by definition
        ASSERT_EQ(a.ids, b.ids) << model->name() << " frame " << fa->number;
        for (std::size_t k = 0; k < a.boxes.size(); ++k)
          EXPECT_TRUE(a.boxes[k] == b.boxes[k]) << model->name() << " frame " << fa->number;
        predictions += static_cast<int>(a.size());
      }
    }
  }
  EXPECT_GT(predictions, 20);
}

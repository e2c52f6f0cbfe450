#include "fvl/pipeline/perception.hpp"

#include <chrono>
#include <cmath>
#include <deque>
#include <map>
#include <mutex>
#include <thread>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/online/replay.hpp"
#include "fvl/perception/detector.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/perception/roi_pool.hpp"
#include "fvl/perception/visual_odometry.hpp"
#include "fvl/pipeline/queue.hpp"

namespace fvl::pipeline {

namespace fs = std::filesystem;
using perception::EgoSource;
using Clock = std::chrono::steady_clock;

Perceiver::~Perceiver() = default;

StageSeconds& StageSeconds::operator+=(const StageSeconds& o) {
  detect += o.detect, read += o.read, track += o.track, flow += o.flow, pool += o.pool, vo += o.vo, total += o.total;
  return *this;
}

std::string stage_speed_summary(const StageSeconds& s, int frames) {
  const auto fps = [&](double seconds) {
    return seconds > 0 ? fmt::format("{:.1f}", frames / seconds) : std::string("-");
  };
  return fmt::format("detect {}, read {}, SORT {}, flow {}, O_t {}, VO {}; whole {} frames/s", fps(s.detect),
                     fps(s.read), fps(s.track), fps(s.flow), fps(s.pool), fps(s.vo), fps(s.total));
}

namespace {

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

using FramePtr = std::shared_ptr<const Frame>;
using MapPtr = std::shared_ptr<const cv::Mat>;

// What the detector stage gives for a frame.
struct Boxes {
  FramePtr frame;
  std::vector<Detection> detections;
  double seconds = 0;
};

// What the motion stage gives for a frame: the flow map O_t is pooled from (frame 0: the map of
// frame 1, see the header) and the pose.
struct Motion {
  int number = 0;
  int span = 1;  // frames since the previous frame delivered (more than 1 after dropped frames)
  MapPtr map;
  std::optional<Pose2> pose;
  double flow_seconds = 0, read_seconds = 0, vo_seconds = 0;
};

// The frame numbers of a recorded video, for the checks that need them before reading it (a
// detections file's frames, an odometry file's length): a folder's by name, a video's by decoding
// it once (containers may state a rounded count).
std::vector<int> recorded_numbers(const fs::path& frames) {
  return perception::FrameSource::open(frames).numbers();
}

}  // namespace

struct LivePerception::Impl {
  PerceptionOptions opt;
  perception::VideoInput input;
  std::unique_ptr<FrameStream> stream;
  VideoInfo info;
  perception::CameraInfo cam;
  int first_number = 0, last_number = 0;
  bool have_first = false;

  // Boxes: the detector, or a file's by frame.
  std::optional<perception::Detector> detector;
  std::vector<Detection> file_detections;
  std::map<int, std::vector<std::size_t>> by_frame;
  int detections = 0;

  // Tracks.
  std::optional<perception::TrackBuilder> builder;
  std::deque<std::pair<int, MapPtr>> maps;  // the last fill_gaps + 1 frames' maps, oldest first

  // Motion (the motion stage's own state).
  std::optional<perception::FlowEstimator> estimator;
  cv::Mat previous_gray;
  std::optional<Motion> pending_first;  // frame 0's motion, until frame 1's map
  EgoSource ego = EgoSource::None;
  std::vector<Pose2> odometry;          // per frame index, when read
  std::map<int, Pose2> poses_by_frame;  // --poses
  std::optional<perception::VisualOdometry> vo;
  std::optional<perception::GroundPoses> ground;
  int motion_index = 0, motion_last = 0;

  // Per frame index, for finish().
  std::vector<Pose2> ego_poses;
  bool all_poses = true;

  StageSeconds seconds;
  double reader_seconds = 0;  // the reader thread's decoding, added once it has ended
  Clock::time_point started;
  bool timing = false;
  int delivered = 0;

  // Concurrency.
  std::unique_ptr<BoundedQueue<FramePtr>> to_detect, to_motion;
  std::unique_ptr<BoundedQueue<Boxes>> detected;
  std::unique_ptr<BoundedQueue<Motion>> moved;
  std::vector<std::thread> threads;
  std::mutex error_mutex;
  std::exception_ptr error;
  bool finished_stream = false;
  std::deque<Boxes> pending_boxes;    // the sequential run's frames between stages
  std::deque<Motion> pending_motion;

  Impl(const perception::VideoInput& in, const PerceptionOptions& o);
  ~Impl() { shutdown(); }

  Boxes detect(FramePtr frame);
  // Motion of `frame`; returns 0, 1 or 2 results (frame 0 waits for frame 1).
  std::vector<Motion> motion(const FramePtr& frame);
  std::vector<Motion> flush_motion();
  Perceived assemble(Boxes boxes, Motion motion);
  std::optional<Perceived> next();

  void start_threads();
  void fail(std::exception_ptr e) {
    {
      std::lock_guard lock(error_mutex);
      if (!error) error = e;
    }
    close_queues();
  }
  void close_queues() {
    for (auto* q : {to_detect.get(), to_motion.get()})
      if (q) q->close();
    if (detected) detected->close();
    if (moved) moved->close();
  }
  void shutdown() {
    if (stream) stream->stop();
    close_queues();
    for (auto& t : threads)
      if (t.joinable()) t.join();
    threads.clear();
  }
  void rethrow() {
    std::lock_guard lock(error_mutex);
    if (error) std::rethrow_exception(error);
  }
};

LivePerception::Impl::Impl(const perception::VideoInput& in, const PerceptionOptions& o) : opt(o), input(in) {
  const perception::ExtractOptions& x = opt.extract;
  SourceOptions so = opt.source;
  so.spec = input.frames.string();
  if (input.fps) so.fps = input.fps;
  so.gray = true;
  stream = FrameStream::open(so);
  const int width = stream->width(), height = stream->height();
  cam = input.camera ? perception::read_camera(*input.camera, width, height) : perception::default_camera(width, height);
  if (input.fps) cam.fps = *input.fps;
  else if (stream->fps_stated()) cam.fps = stream->fps();
  if (!(cam.fps > 0)) throw InputError(input.name, fmt::format("the frame rate must be positive, got {}", cam.fps));
  info = {input.name, width, height, cam.fps, x.source, input.split};

  const bool recorded = stream->kind() == SourceKind::Folder || stream->kind() == SourceKind::File;
  std::optional<std::vector<int>> numbers;
  auto frame_numbers = [&]() -> const std::vector<int>& {
    if (!numbers) numbers = recorded_numbers(input.frames);
    return *numbers;
  };

  // Boxes.
  if (x.detector) {
    detector.emplace(*x.detector);
  } else {
    if (input.detections.empty())
      throw InputError(input.name, "no detections file and no detector: give a detections file (`detections=FILE`) or a detector");
    if (!fs::exists(input.detections)) throw InputError(input.detections.string(), "no such detections file");
    if (!recorded)
      throw InputError(input.detections.string(), "a detections file goes with recorded frames (a folder or a video "
                                                  "file), not a camera or a stream: use the detector");
    file_detections = read_detections(input.detections);
    const auto& n = frame_numbers();
    for (std::size_t i = 0; i < file_detections.size(); ++i) {
      const Detection& d = file_detections[i];
      if (d.frame < n.front() || d.frame > n.back())
        throw InputError(input.detections.string(),
                         fmt::format("a detection in frame {}, outside the frames {}..{} of {}", d.frame, n.front(),
                                     n.back(), input.frames.string()));
      by_frame[d.frame].push_back(i);
    }
    detections = static_cast<int>(file_detections.size());
    if (opt.tracked_input) {
      for (const Detection& d : file_detections)
        if (d.id < 0)
          throw InputError(input.detections.string(),
                           fmt::format("some boxes have track ids and some have none (-1, frame {}): give either "
                                       "tracked boxes or raw detections",
                                       d.frame));
      std::map<std::pair<int, int>, int> seen;
      for (const Detection& d : file_detections)
        if (!seen.emplace(std::make_pair(d.frame, d.id), 1).second)
          throw InputError(input.detections.string(), fmt::format("frame {}: track {} has two boxes", d.frame, d.id));
    }
  }
  if (!opt.tracked_input) builder.emplace(perception::TrackBuilderOptions{x.sort, x.backfill, x.fill_gaps, opt.keep_tracks ? 0 : opt.retain});

  // Flow, also for the visual odometry that reads it.
  if ((opt.flow || x.vo.tracker == perception::VoTracker::Flow) && !input.flow_dir) estimator.emplace(x.flow);

  // Ego poses.
  ego = x.ego;
  if (!opt.poses_by_frame.empty()) {
    // One pose per frame, by number (a file may hold more).
    if (!recorded)
      throw InputError(opt.poses_by_frame.string(), "a pose file goes with recorded frames (a folder or a video file)");
    poses_by_frame = perception::read_ego_poses_by_frame(opt.poses_by_frame);
    for (int n : frame_numbers()) {
      const auto it = poses_by_frame.find(n);
      if (it == poses_by_frame.end())
        throw InputError(opt.poses_by_frame.string(), fmt::format("no ego pose for frame {}", n));
      odometry.push_back(it->second);
    }
    ego = EgoSource::Odometry;
  } else {
    if (ego == EgoSource::Auto) ego = input.odometry ? EgoSource::Odometry : EgoSource::Vo;
    if (ego == EgoSource::Odometry && !input.odometry)
      throw InputError(input.name, setting("ego", "odometry") + " needs an odometry file");
    const double pitch = cam.pitch_deg * M_PI / 180.0;
    if (input.odometry && ego != EgoSource::None) {
      if (!recorded)
        throw InputError(input.odometry->string(), "an odometry file goes with recorded frames (a folder or a video "
                                                   "file), not a camera or a stream");
      const auto t0 = Clock::now();
      odometry = perception::read_ego_poses(*input.odometry, static_cast<int>(frame_numbers().size()), cam.fps, pitch);
      seconds.vo += since(t0);
    }
    if (ego == EgoSource::Vo) {
      perception::VoOptions vo_options = x.vo;
      if (input.camera) {
        vo_options.camera_height_m = cam.height_m;
        vo_options.pitch_rad = pitch;
      }
      vo.emplace(cam.camera, vo_options);
      ground.emplace(vo_options.pitch_rad);
    }
  }
  if (opt.concurrent) start_threads();
}

Boxes LivePerception::Impl::detect(FramePtr frame) {
  Boxes b;
  b.frame = std::move(frame);
  if (detector) {
    const auto t0 = Clock::now();
    b.detections = detector->detect(b.frame->bgr, b.frame->number);
    b.seconds = since(t0);
  } else if (const auto it = by_frame.find(b.frame->number); it != by_frame.end()) {
    for (std::size_t i : it->second) b.detections.push_back(file_detections[i]);
  }
  return b;
}

std::vector<Motion> LivePerception::Impl::motion(const FramePtr& frame) {
  Motion m;
  m.number = frame->number;
  const int i = motion_index++;
  m.span = i > 0 ? frame->number - motion_last : 1;
  motion_last = frame->number;
  cv::Mat raw;  // the map over the whole span (the visual odometry carries its points through it)
  if (i > 0 && (opt.flow || (vo && vo->options().tracker == perception::VoTracker::Flow))) {
    if (input.flow_dir) {
      // The simulator's and FlowNet-style folders name each map after its frame.
      const std::string stem = stream->kind() == SourceKind::Folder ? fs::path(stream->describe(*frame)).stem().string()
                                                                    : fmt::format("{:06d}", frame->number);
      const fs::path file = *input.flow_dir / (stem + ".flo");
      const auto t0 = Clock::now();
      cv::Mat f = read_flo(file);
      m.read_seconds += since(t0);
      if (f.cols != info.width || f.rows != info.height)
        throw InputError(file.string(), fmt::format("flow is {} x {}, the frames {} x {}", f.cols, f.rows, info.width,
                                                    info.height));
      raw = std::move(f);
    } else {
      const auto t0 = Clock::now();
      raw = estimator->causal_flow(previous_gray, frame->gray);
      m.flow_seconds += since(t0);
    }
    // O_t is the motion per frame, also over dropped frames.
    if (opt.flow) m.map = std::make_shared<const cv::Mat>(m.span > 1 ? cv::Mat(raw / m.span) : raw);
  }
  if (vo) {
    const auto t0 = Clock::now();
    std::optional<double> step;
    if (i > 0 && static_cast<int>(odometry.size()) > i)
      step = std::hypot(odometry[i].x - odometry[i - 1].x, odometry[i].z - odometry[i - 1].z);
    m.pose = ground->add(vo->add_frame(frame->gray, step, raw.empty() ? nullptr : &raw));
    m.vo_seconds += since(t0);
  }
  previous_gray = frame->gray;
  std::vector<Motion> out;
  if (i == 0) {
    pending_first = std::move(m);
    return out;
  }
  if (pending_first) {
    pending_first->map = m.map;  // frame 0 reuses the pair (0, 1)
    out.push_back(std::move(*pending_first));
    pending_first.reset();
  }
  out.push_back(std::move(m));
  return out;
}

std::vector<Motion> LivePerception::Impl::flush_motion() {
  std::vector<Motion> out;
  if (pending_first) out.push_back(std::move(*pending_first));
  pending_first.reset();
  return out;
}

Perceived LivePerception::Impl::assemble(Boxes boxes, Motion motion) {
  Perceived p;
  p.frame = *boxes.frame;
  const int index = p.frame.index, number = p.frame.number;
  const int skipped = have_first ? number - last_number - 1 : 0;
  if (!have_first) first_number = number, have_first = true;
  last_number = number;
  seconds.detect += boxes.seconds;
  if (detector) detections += static_cast<int>(boxes.detections.size());
  seconds.flow += motion.flow_seconds;
  seconds.read += motion.read_seconds;
  seconds.vo += motion.vo_seconds;

  // The car's pose.
  if (vo) {
    p.pose = motion.pose;
  } else if (!odometry.empty()) {
    p.pose = odometry.at(static_cast<std::size_t>(index));
    if (opt.plan_frames > 0) p.planned = planned_ego_at(odometry, index, opt.plan_frames);
  }
  if (skipped > 0 && p.pose && !ego_poses.empty() && all_poses) {
    const Pose2 a = ego_poses.back(), b = *p.pose;
    for (int k = 1; k <= skipped; ++k) {
      const double s = double(k) / (skipped + 1);
      p.skipped_poses.push_back({a.yaw + s * (b.yaw - a.yaw), a.x + s * (b.x - a.x), a.z + s * (b.z - a.z)});
    }
    ego_poses.insert(ego_poses.end(), p.skipped_poses.begin(), p.skipped_poses.end());
  } else if (skipped > 0) {
    all_poses = false;
  }
  if (p.pose) ego_poses.push_back(*p.pose);
  else all_poses = false;

  // The maps of the last frames, for the boxes filled in a gap.
  if (motion.map) {
    maps.emplace_back(number, motion.map);
    while (static_cast<int>(maps.size()) > opt.extract.fill_gaps + 1) maps.pop_front();
  }
  // A frame's own map; for a frame that was dropped (never processed), the map of the first frame
  // processed after it, whose flow spans the dropped frames (per frame: divided by the span).
  auto map_of = [&](int frame) -> const cv::Mat* {
    for (const auto& [f, m] : maps)
      if (f >= frame) return m.get();
    return nullptr;
  };
  double pool_seconds = 0;
  auto pool = [&](const cv::Mat* map, const Box& b) -> std::optional<FlowFeature> {
    if (!map) return std::nullopt;
    const auto t0 = Clock::now();
    FlowFeature o = perception::roi_pool_feature(*map, b, opt.extract.roi);
    pool_seconds += since(t0);
    return o;
  };

  const cv::Mat* map = motion.map.get();
  if (!builder) {
    // Boxes with track ids, as given.
    for (const Detection& d : boxes.detections) {
      LiveTrack t;
      t.id = d.id;
      t.box = d.box;
      t.flow = pool(map, d.box);
      p.tracks.push_back(std::move(t));
    }
    std::sort(p.tracks.begin(), p.tracks.end(), [](const LiveTrack& a, const LiveTrack& b) { return a.id < b.id; });
  } else {
    std::vector<Box> b;
    std::vector<double> s;
    for (const Detection& d : boxes.detections) b.push_back(d.box), s.push_back(d.score);
    const auto t0 = Clock::now();
    for (int f = number - skipped; f < number; ++f) builder->update(f, {}, {});  // dropped: tracks coast
    const auto& updates = builder->update(number, b, s);
    seconds.track += since(t0);
    for (const perception::TrackUpdate& u : updates) {
      LiveTrack t;
      t.id = u.id;
      t.box = u.box;
      t.confirmed = u.confirmed;
      const auto& entries = builder->entries(u.id);
      for (std::size_t k = entries.size() - 1 - static_cast<std::size_t>(u.filled); k + 1 < entries.size(); ++k) {
        const perception::TrackEntry& e = entries[k];
        t.filled.push_back(e.box);
        if (const auto o = pool(map_of(e.frame), e.box)) {
          t.filled_flow.push_back(*o);
          builder->set_flow(u.id, e.frame, *o);
        }
      }
      if ((t.flow = pool(map, u.box))) builder->set_flow(u.id, number, *t.flow);
      p.tracks.push_back(std::move(t));
    }
  }
  seconds.pool += pool_seconds;
  return p;
}

void LivePerception::Impl::start_threads() {
  const bool live = stream->live();
  const std::size_t depth = live ? 1 : 2;
  to_detect = std::make_unique<BoundedQueue<FramePtr>>(depth);
  to_motion = std::make_unique<BoundedQueue<FramePtr>>(depth);
  detected = std::make_unique<BoundedQueue<Boxes>>(depth);
  moved = std::make_unique<BoundedQueue<Motion>>(depth + 1);
  auto guarded = [this](auto body) {
    return [this, body] {
      try {
        body();
      } catch (...) {
        fail(std::current_exception());
      }
    };
  };
  threads.emplace_back(guarded([this] {
    double read = 0;
    while (true) {
      const auto t0 = Clock::now();
      std::optional<Frame> f = stream->next();
      read += since(t0);
      if (!f) break;
      auto ptr = std::make_shared<const Frame>(std::move(*f));
      if (!to_detect->push(ptr) || !to_motion->push(ptr)) break;
    }
    reader_seconds = stream->live() ? 0.0 : read;  // a live source's wait is not decoding
    to_detect->close();
    to_motion->close();
  }));
  threads.emplace_back(guarded([this] {
    while (auto f = to_detect->pop())
      if (!detected->push(detect(std::move(*f)))) return;
    detected->close();
  }));
  threads.emplace_back(guarded([this] {
    while (auto f = to_motion->pop())
      for (Motion& m : motion(*f))
        if (!moved->push(std::move(m))) return;
    for (Motion& m : flush_motion()) moved->push(std::move(m));
    moved->close();
  }));
}

std::optional<Perceived> LivePerception::Impl::next() {
  if (!timing) started = Clock::now(), timing = true;
  if (finished_stream) return std::nullopt;
  std::optional<Boxes> b;
  std::optional<Motion> m;
  if (opt.concurrent) {
    b = detected->pop();
    m = b ? moved->pop() : std::nullopt;
    rethrow();
  } else {
    // One stage after another, on this thread: motion runs one frame ahead of the boxes' frame
    // only for frame 0 (which waits for frame 1's map).
    for (;;) {
      if (!pending_boxes.empty() && !pending_motion.empty()) break;
      const auto t0 = Clock::now();
      std::optional<Frame> f = stream->next();
      if (!stream->live()) seconds.read += since(t0);
      if (!f) {
        for (Motion& x : flush_motion()) pending_motion.push_back(std::move(x));
        break;
      }
      auto ptr = std::make_shared<const Frame>(std::move(*f));
      pending_boxes.push_back(detect(ptr));
      for (Motion& x : motion(ptr)) pending_motion.push_back(std::move(x));
    }
    if (!pending_boxes.empty() && !pending_motion.empty()) {
      b = std::move(pending_boxes.front());
      pending_boxes.pop_front();
      m = std::move(pending_motion.front());
      pending_motion.pop_front();
    }
  }
  if (!b || !m) {
    finished_stream = true;
    seconds.total = since(started);
    return std::nullopt;
  }
  if (b->frame->number != m->number)
    throw std::logic_error(fmt::format("pipeline: frame {} joined with the motion of frame {}", b->frame->number, m->number));
  Perceived p = assemble(std::move(*b), std::move(*m));
  ++delivered;
  return p;
}

}  // namespace fvl::pipeline

namespace fvl::pipeline {

LivePerception::LivePerception(const perception::VideoInput& input, const PerceptionOptions& options)
    : impl_(std::make_unique<Impl>(input, options)) {}
LivePerception::~LivePerception() = default;

std::optional<Perceived> LivePerception::next() { return impl_->next(); }
void LivePerception::stop() {
  impl_->stream->stop();
  impl_->close_queues();
  impl_->finished_stream = true;
}
const VideoInfo& LivePerception::video() const { return impl_->info; }
int LivePerception::dropped() const { return impl_->stream->dropped(); }
bool LivePerception::live() const { return impl_->stream->live(); }
std::string LivePerception::ended_early() const { return impl_->stream->ended_early(); }
int LivePerception::frames() const { return impl_->delivered; }
std::optional<int> LivePerception::frame_count() const { return impl_->stream->frame_count(); }
StageSeconds LivePerception::seconds() const {
  StageSeconds s = impl_->seconds;
  s.read += impl_->reader_seconds;  // (complete once the frames have ended)
  return s;
}

std::string LivePerception::ego_source() const {
  const Impl& s = *impl_;
  if (s.vo) return "visual odometry" + std::string(s.odometry.empty() ? "" : " scaled by odometry");
  if (!s.poses_by_frame.empty()) return "poses " + s.opt.poses_by_frame.string();
  if (s.ego == EgoSource::Odometry) return "odometry " + s.input.odometry->string();
  return "none";
}

ExtractedVideo LivePerception::finish() {
  Impl& s = *impl_;
  if (!s.opt.keep_tracks) throw std::logic_error("LivePerception::finish: tracks not kept (keep_tracks)");
  while (s.next()) {
  }
  s.shutdown();
  s.rethrow();
  ExtractedVideo out;
  out.info = s.info;
  out.frames = s.delivered;
  out.detections = s.detections;
  out.camera_source = s.cam.source;
  out.ego_source = ego_source();
  if (s.vo)
    for (const auto& st : s.vo->status()) out.vo_held_frames += st.kind == perception::VoFrameStatus::Held;
  if (s.all_poses && s.ego != EgoSource::None) out.ego = s.ego_poses;
  if (s.builder) {
    out.tracks = s.builder->finish(s.opt.extract.min_track_frames);
    for (Track& t : out.tracks) {
      t.video = s.info.name;
      t.width = s.info.width;
      t.height = s.info.height;
      t.fps = s.info.fps;
      if (out.frames < 2) t.flow.clear();  // no pair of frames, no flow
      if (!out.ego.empty())
        for (int f : t.frames) t.ego.push_back(out.ego[static_cast<std::size_t>(f - s.first_number)]);
    }
  }
  out.seconds = s.seconds;
  out.seconds.read += s.reader_seconds;
  return out;
}

}  // namespace fvl::pipeline

#pragma once
// The perception half of the pipeline (the paper's input pipeline, Experiments, "Dataset"), frame
// by frame: camera frame -> detector (or a detections file) -> SORT tracks (TrackBuilder: back-
// filling and gap filling) -> dense flow of the pair (t-1, t) and O_t pooled at every track box ->
// the camera car's pose (visual odometry, or the user's odometry) -> one Perceived per frame,
// which the online predictor reads, and, after the last frame, the tracks as a track store keeps
// them (finish()).
//
// Everything a Perceived holds uses frames up to its own (data/track.hpp's causality): SORT's
// matches, the flow of (t-1, t), the poses up to t; boxes filled in a gap are delivered with the
// frame that ended the gap. One exception, stated: frame 0 has no predecessor, so its O_0 is
// pooled from the map of the pair (0, 1) (data/track.hpp) and frame 0 is delivered together with
// frame 1.
//
// Dropped frames (a live source that runs ahead): SORT still advances through them (its tracks
// coast), a track seen again within fill_gaps frames gets the dropped frames' boxes filled, the
// flow of the pair that spans the drop is divided by the frames it spans (the motion per frame,
// which O_t is), and the car's poses at the dropped frames are interpolated.
//
// Concurrency (`concurrent`): the detector runs on a thread of its own, the flow and the visual
// odometry on another, each over the frames in order, a few frames ahead of the tracking, which
// joins them on the calling thread. The results are those of the sequential run, bit for bit;
// only the time differs. With a live source the queues hold one frame, so a slow stage makes the
// source drop frames instead of a backlog growing.

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fvl/data/track.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/perception/track_builder.hpp"
#include "fvl/pipeline/source.hpp"

namespace fvl::pipeline {

/// A track at one frame, as the predictor and the sinks see it.
struct LiveTrack {
  int id = 0;
  Box box;                          ///< X_t
  bool confirmed = true;            ///< SORT has reported it (TrackUpdate::confirmed)
  std::optional<FlowFeature> flow;  ///< O_t, when computed
  /// Boxes filled in now for the frames the track missed just before this one (gap filling;
  /// oldest first, the frames number - filled.size() .. number - 1), with their O_t when computed.
  std::vector<Box> filled;
  std::vector<FlowFeature> filled_flow;
};

/// Seconds each stage took (wall clock, on its own thread), summed over frames.
struct StageSeconds {
  double detect = 0;  ///< the detector (0 with a detections file)
  double read = 0;    ///< decoding the frames (and reading .flo files)
  double track = 0;   ///< SORT and gap filling
  double flow = 0;    ///< dense flow of each pair
  double pool = 0;    ///< ROI pooling of O_t at the track boxes
  double vo = 0;      ///< visual odometry, or reading the odometry file
  double total = 0;   ///< the whole run (its wall time)
  StageSeconds& operator+=(const StageSeconds& o);
};

/// "detect 14.2, read 310, SORT 9000, flow 25.1, O_t 2100, VO 40.3; whole 8.1 frames/s": each
/// stage's frames per second over `frames` frames, then the whole pipeline's.
std::string stage_speed_summary(const StageSeconds& s, int frames);

/// What the pipeline has at one camera frame.
struct Perceived {
  Frame frame;                    ///< the image and its number, index and arrival time
  std::vector<LiveTrack> tracks;  ///< tracks with a box at this frame, by increasing id
  std::optional<Pose2> pose;      ///< the camera car's pose (any fixed frame per video)
  /// The car's planned ego-motion E_{t+1..t+delta} when its future poses are on record (an
  /// odometry file, a store): what a planner would give (online/replay.hpp's planned_ego_at).
  /// Empty when the poses come as the drive goes (visual odometry, a camera).
  std::vector<Pose2> planned;
  int dropped_before = 0;         ///< frames the source dropped since the previous one delivered
  /// After dropped frames: the car's poses at them, interpolated between the poses before and
  /// now (the online predictor's pose history goes on through them).
  std::vector<Pose2> skipped_poses;
};

/// A source of Perceived frames: the live perception below, or the replay of a track store.
class Perceiver {
 public:
  virtual ~Perceiver();
  /// The next frame; none at the end (or after stop()).
  virtual std::optional<Perceived> next() = 0;
  /// Ends the run early (a stop request): the source stops, next() returns nothing.
  virtual void stop() = 0;
  /// The video: name, image size, frame rate.
  virtual const VideoInfo& video() const = 0;
  /// Frames dropped by a live source so far.
  virtual int dropped() const { return 0; }
  /// The frames arrive on their own clock (a camera, a stream, a realtime replay).
  virtual bool live() const { return false; }
  /// Why the frames ended before their end ("" if they did not).
  virtual std::string ended_early() const { return ""; }
  /// Frames delivered so far.
  virtual int frames() const = 0;
  /// Frames the source holds, when known in advance (progress bars).
  virtual std::optional<int> frame_count() const { return std::nullopt; }
};

struct PerceptionOptions {
  perception::ExtractOptions extract;  ///< SORT, filling, flow, ROI grid, VO, ego source, detector
  /// Compute O_t (a model or the store needs it); without, LiveTrack::flow stays empty.
  bool flow = true;
  /// Detector and motion on threads of their own (see above); the results do not depend on it.
  bool concurrent = true;
  /// Keep every box of every track for finish() (a track store); without, only the last
  /// `retain` boxes per track (bounded memory on an endless drive).
  bool keep_tracks = true;
  int retain = 64;
  /// Deliver the future poses' plan (Perceived::planned) over this many frames when the poses
  /// are on record; 0: none.
  int plan_frames = 0;
  /// The source: realtime replay, frame rate override (VideoInput::fps also sets it).
  SourceOptions source;
  /// The detections carry track ids (MOT ground truth, a tracker's output): tracks by id, no
  /// SORT, no filling, gaps kept. Otherwise ids are ignored and SORT tracks the boxes.
  bool tracked_input = false;
  /// Ego poses by frame number ("frame yaw x z", KITTI oxts: perception::read_ego_poses_by_frame),
  /// instead of VideoInput::odometry's one pose per frame.
  std::filesystem::path poses_by_frame;
};

/// What finish() gives: the video's tracks as the store keeps them.
struct ExtractedVideo {
  VideoInfo info;
  std::vector<Track> tracks;
  std::vector<Pose2> ego;            ///< per frame (empty without ego poses)
  std::string ego_source;            ///< "visual odometry", "odometry <file>", ...
  std::string camera_source;
  int vo_held_frames = 0;            ///< frames where VO held its motion
  int detections = 0;                ///< boxes detected or read
  int frames = 0;
  StageSeconds seconds;
};

class LivePerception : public Perceiver {
 public:
  /// Opens the source and reads the camera, odometry and detections files; InputError naming the
  /// file at fault.
  LivePerception(const perception::VideoInput& input, const PerceptionOptions& options);
  ~LivePerception() override;

  std::optional<Perceived> next() override;
  void stop() override;
  const VideoInfo& video() const override;
  int dropped() const override;
  bool live() const override;
  std::string ended_early() const override;
  int frames() const override;
  std::optional<int> frame_count() const override;

  /// After the last frame: the tracks SORT confirmed with their boxes, O_t and ego poses (what
  /// the batch extraction wrote), and how the run went. Needs PerceptionOptions::keep_tracks.
  ExtractedVideo finish();
  /// The stages' seconds so far (complete once the frames have ended).
  StageSeconds seconds() const;
  /// The flow and ego settings in use, for the log ("visual odometry", "odometry FILE", ...).
  std::string ego_source() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fvl::pipeline

// `fvl run`: the in-car assistant. Frames from a camera, a network stream, a video file or a
// folder go through the pipeline (detector, SORT, flow and O_t, visual odometry, the online
// predictor), and each frame's predictions come out as soon as it is done: JSON Lines on
// standard output (pipeline/live_output.hpp), and optionally drawn into an MP4 or a window.
#include <cstdio>

#include <fmt/format.h>

#include "command.hpp"
#include "predict_options.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/pipeline/extract.hpp"
#include "fvl/pipeline/live_output.hpp"
#include "fvl/pipeline/predict.hpp"
#include "fvl/pipeline/source.hpp"

namespace fvl::cli {
namespace cmd_run {
namespace {

namespace fs = std::filesystem;

struct RunCli {
  std::string source, jsonl = "-", mp4, store, video_name, odometry, detections;
  bool realtime = false, show = false, sequential = false;
  double fps = 0, timeout = 10;
  ModelChoice models;
  PerceptionCli perception;
};

void run(RunCli& o) {
  // The JSON Lines may go to standard output: everything for a person goes to standard error.
  std::FILE* log = stderr;
  pipeline::PredictOptions predict = resolve_models(o.models, /*ego_known=*/true, log);
  perception::VideoInput v;
  v.frames = o.source;
  v.name = o.video_name.empty() ? (pipeline::classify_source(o.source) == pipeline::SourceKind::Folder ||
                                           pipeline::classify_source(o.source) == pipeline::SourceKind::File
                                       ? perception::default_video_name(o.source)
                                       : std::string("camera"))
                                : o.video_name;
  if (!o.perception.camera.empty()) v.camera = o.perception.camera;
  if (!o.odometry.empty()) v.odometry = o.odometry;
  if (o.fps > 0) v.fps = o.fps;
  pipeline::PerceptionOptions pp;
  v.detections = o.detections;
  pp.extract = resolve_perception(o.perception, /*detect=*/o.detections.empty());
  pp.extract.source = "run";
  pp.flow = true;
  pp.concurrent = !o.sequential;
  pp.keep_tracks = !o.store.empty();
  pp.plan_frames = pipeline::longest_future(predict.models);
  pp.source.realtime = o.realtime;
  pp.source.timeout_seconds = o.timeout;
  predict.max_gap = pp.extract.fill_gaps;
  pipeline::LivePerception in(v, pp);
  pipeline::Predictors predictors(predict, in.video());
  std::fprintf(log, "%s: %s %s, %d x %d at %.1f frames/s%s; ego: %s\n", in.video().name.c_str(),
               to_string(pipeline::classify_source(o.source)), o.source.c_str(), in.video().width, in.video().height,
               in.video().fps, in.live() ? " (live: frames not taken in time are dropped)" : "", in.ego_source().c_str());

  pipeline::JsonLines jsonl(o.jsonl);
  std::vector<pipeline::Sink*> sinks{&jsonl};
  std::unique_ptr<pipeline::LiveVideo> video;
  if (!o.mp4.empty() || o.show) {
    pipeline::LiveVideoOptions lv;
    lv.mp4 = o.mp4;
    lv.window = o.show;
    sinks.push_back((video = std::make_unique<pipeline::LiveVideo>(lv)).get());
  }
  Progress bar(in.video().name, in.frame_count().value_or(0), "frames");
  const pipeline::RunStats stats = pipeline::run(in, &predictors, sinks, &bar);
  bar.finish();
  std::fprintf(log, "%s\n", stats.summary().c_str());
  if (!stats.ended_early.empty()) std::fprintf(log, "the frames ended early: %s\n", stats.ended_early.c_str());
  if (video && !o.mp4.empty()) std::fprintf(log, "video: %s (%d frames)\n", o.mp4.c_str(), video->frames());
  if (o.jsonl != "-") std::fprintf(log, "predictions: %s (%d lines)\n", o.jsonl.c_str(), stats.frames);
  // Ctrl-C is how a camera run ends: the tracks seen until then are stored too.
  if (!o.store.empty()) {
    const pipeline::ExtractedVideo x = in.finish();
    pipeline::store_video(o.store, x, pp.extract, /*replace=*/true);
    std::fprintf(log, "store: %s (%zu tracks)\n", o.store.c_str(), x.tracks.size());
  }
  if (stats.stopped)
    throw Stopped(stop_signal(), fmt::format("stopped after {} frames; the outputs are closed and whole", stats.frames));
}

RegisterCommand reg(62, [](CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "run",
      "The live assistant: frames from a camera (/dev/videoN), a stream URL, a video file or a folder through the "
      "detector, SORT, flow, visual odometry and the online predictor; each frame's predictions as JSON Lines as soon "
      "as it is done");
  static RunCli o;
  o.perception = PerceptionCli::live();
  cmd->add_option("--source", o.source,
                  "Frames: a camera device (/dev/video0, or 0), a stream URL (rtsp://, http://, udp://...), a video "
                  "file or a folder of images")
      ->required();
  cmd->add_flag("--realtime", o.realtime,
                "Replay a video file or folder at its frame rate, as a camera delivers it (frames not taken in time "
                "are dropped and counted)");
  cmd->add_option("--jsonl", o.jsonl, "Where the JSON Lines go: - for standard output, or a file")->capture_default_str();
  cmd->add_option("--mp4", o.mp4, "Also draw each frame (past trail, each model's prediction) into this video file");
  cmd->add_flag("--show", o.show, "Also show the drawn frames in a window (needs a display)");
  cmd->add_option("--store", o.store, "Also write the tracks to a track store at the end (fvl extract's output)");
  cmd->add_option("--detections", o.detections,
                  "A recorded video's detections (MOT or KITTI-detector text, tracked here with SORT) instead of the "
                  "detector");
  cmd->add_option("--odometry", o.odometry,
                  "The car's poses of a recorded video (pose file, CAN CSV, KITTI oxts) instead of visual odometry");
  cmd->add_option("--video-name", o.video_name, "Name of the video (default: the file's or folder's, or camera)");
  cmd->add_option("--fps", o.fps, "Frame rate (0: the source's, else the camera file's, else 10)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--timeout", o.timeout, "Seconds a camera or stream may take to open or to deliver a frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--sequential", o.sequential,
                "Run the stages one after another on one thread (the same predictions, slower; for comparison)");
  add_model_options(cmd, o.models);
  add_perception_options(cmd, o.perception);
  cmd->callback([] { run(o); });
});

}  // namespace
}  // namespace cmd_run
}  // namespace fvl::cli

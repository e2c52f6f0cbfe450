// `fvl predict`: the pipeline over a recorded drive with the drawing and CSV sinks
// (pipeline/predict.hpp): each frame's predictions, drawn like the paper's Fig. 4.
#include <algorithm>
#include <cstdio>

#include <fmt/format.h>

#include "command.hpp"
#include "predict_options.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/data/store.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/pipeline/live_output.hpp"
#include "fvl/pipeline/predict.hpp"

namespace fvl::cli {
namespace cmd_predict {
namespace {

namespace fs = std::filesystem;

struct PredictCli {
  std::string frames, video_file, store, detections, truth, poses, out, video_name, jsonl;
  double fps = 0;
  ModelChoice models;
  PerceptionCli perception;
  bool png = true, video = true;
  int png_every = 1;
  int first = 0, last = 0;
  bool intermediate = false;
  int best_frames = 0;
};

void run(PredictCli& o) {
  if (!o.store.empty() && !is_track_store(o.store))
    throw InputError(o.store, "--store: not a track store (no store.json)");
  pipeline::DriveFiles files;
  if (!o.video_file.empty()) {
    if (!o.frames.empty()) throw InputError("fvl predict", "give either --frames DIR or --video FILE");
    if (!perception::is_video_file(o.video_file))
      throw InputError(o.video_file, "--video takes a video file (a folder of frames: --frames)");
    files.frames = o.video_file;
  } else if (o.frames.empty()) {
    throw InputError("fvl predict", "give either --frames DIR or --video FILE");
  } else if (perception::is_video_file(o.frames)) {
    throw InputError(o.frames, "--frames takes a folder of images (a video file: --video)");
  } else {
    files.frames = o.frames;
  }
  files.store = o.store;
  files.detections = o.detections;
  files.truth = o.truth;
  files.poses = o.poses;
  files.camera = o.perception.camera;
  files.video = o.video_name;
  files.fps = o.fps;
  const bool detect = o.store.empty() && o.detections.empty();
  const OutputLock lock(o.out);
  const pipeline::PredictOptions predict = resolve_models(o.models, pipeline::drive_has_ego(files), stdout);
  // Frames alone give poses frame by frame (visual odometry), never the future ones a plan needs.
  const bool reads_e =
      std::any_of(predict.models.begin(), predict.models.end(), [](const auto& m) { return m->uses_planned_ego(); });
  if (reads_e && predict.ego == EgoSource::Planned && o.store.empty() && o.poses.empty())
    throw InputError("--ego planned", "needs the drive's recorded future poses: give --poses, or --store of the drive "
                                      "extracted first (fvl extract); or --ego predicted");
  const perception::ExtractOptions perception = resolve_perception(o.perception, detect);
  if (detect)
    std::printf("no --detections or --store: detecting and tracking with %s, SORT, DIS flow, visual odometry%s; the "
                "tracks go to %s\n",
                perception.detector->model.filename().c_str(),
                o.perception.camera.empty() ? " (no --camera: an 80 deg field of view 1.5 m above the road)" : "",
                (fs::path(o.out) / "store").c_str());
  pipeline::PictureOptions po;
  po.out = o.out;
  po.png = o.png;
  po.video = o.video;
  po.png_every = o.png_every;
  po.first = o.first;
  po.last = o.last;
  po.style.intermediate_boxes = o.intermediate;
  po.best_frames = o.best_frames;
  std::unique_ptr<pipeline::JsonLines> jsonl;
  std::vector<pipeline::Sink*> extra;
  if (!o.jsonl.empty()) extra.push_back((jsonl = std::make_unique<pipeline::JsonLines>(o.jsonl)).get());
  const pipeline::DriveResult d = pipeline::predict_drive(files, predict, po, perception, extra);
  const pipeline::PictureResult& r = d.pictures;
  if (d.extracted)
    std::printf("  store:       %s (%zu tracks, ego: %s, camera: %s)\n", d.store.c_str(), d.extracted->tracks.size(),
                d.extracted->ego_source.c_str(), d.extracted->camera_source.c_str());
  std::printf("drew %d frames, %lld predictions (%s)\n", r.frames, static_cast<long long>(r.predictions),
              d.stats.summary().c_str());
  if (!d.stats.ended_early.empty()) std::printf("  the frames ended early: %s\n", d.stats.ended_early.c_str());
  if (!r.pngs.empty()) std::printf("  frames:      %s (%zu PNGs)\n", r.pngs.front().parent_path().c_str(), r.pngs.size());
  if (!r.video.empty()) std::printf("  video:       %s (%s)\n", r.video.c_str(), r.codec.c_str());
  std::printf("  predictions: %s\n", r.csv.c_str());
  if (!r.samples_csv.empty()) std::printf("  samples:     %s\n", r.samples_csv.c_str());
  if (!o.jsonl.empty()) std::printf("  per frame:   %s (JSON Lines)\n", o.jsonl.c_str());
  for (const auto& [frame, png] : r.best) std::printf("  best frame %d: %s\n", frame, png.c_str());
  if (r.showcase_frame)
    std::printf("  the frame that shows the most: %d%s%s\n", r.showcase_frame, r.showcase_png.empty() ? "" : ", ",
                r.showcase_png.c_str());
}

RegisterCommand reg(60, [](CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "predict",
      "Predict future boxes over a recorded drive, frame by frame as in the car, and draw them (past trail, each "
      "model's future, the true future)");
  static PredictCli o;
  cmd->add_option("--frames", o.frames, "Folder of the camera frames (000001.png ...: frame numbers as in the "
                                        "detection file)");
  cmd->add_option("--video", o.video_file, "Or a video file (MP4, AVI, ...; frames numbered 1, 2, ... as fvl detect "
                                           "--video numbers them)");
  cmd->add_option("--detections", o.detections,
                  "Boxes, MOT text (frame,id,x,y,w,h,...) or KITTI detector output: with track ids (gt.txt, a "
                  "tracker's output) or without (id -1: tracked here with SORT). Without --detections or --store the "
                  "detector finds the vehicles (--detector), and the tracks of the run go to OUT/store as fvl extract "
                  "writes them");
  cmd->add_option("--store", o.store,
                  "Or a track store (fvl extract --out): its tracks, O_t and ego poses as extracted, replayed frame "
                  "by frame; --video-name picks the video when it holds several");
  add_model_options(cmd, o.models);
  cmd->add_option("--out", o.out, "Output folder: frames/*.png, <video>.mp4, predictions.csv (samples.csv with --samples)")->required();
  cmd->add_option("--truth", o.truth,
                  "True boxes with track ids (MOT), drawn as the true future (default: each track's own later boxes)");
  cmd->add_option("--poses", o.poses,
                  "Ego poses of the camera car ('frame yaw x z' lines, e.g. ego_poses.txt, or KITTI oxts), one per "
                  "frame; with --detections, for the -E models and Conv1D");
  cmd->add_option("--video-name", o.video_name, "Name in captions and of the video file (default: the folder's)");
  add_perception_options(cmd, o.perception);
  cmd->add_option("--fps", o.fps, "Frame rate (0: the video file's, else the camera file's, else 10)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--jsonl", o.jsonl, "Also write every frame's predictions as JSON Lines (fvl run's output) to FILE");
  cmd->add_option("--first", o.first, "First frame to draw (0: the first)");
  cmd->add_option("--last", o.last, "Last frame to draw (0: the last)");
  cmd->add_option("--png-every", o.png_every, "Write every n-th drawn frame as PNG")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_flag("!--no-png", o.png, "Write no PNG frames");
  cmd->add_flag("!--no-video", o.video, "Write no video");
  cmd->add_flag("--all-boxes", o.intermediate, "Also draw the boxes of the intermediate future frames");
  cmd->add_option("--best-frames", o.best_frames,
                  "Also write the N frames that show the most (near vehicles on which the models and the truth "
                  "disagree, little overlap; at least tau frames apart) to OUT/best/")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([] { run(o); });
});

}  // namespace
}  // namespace cmd_predict
}  // namespace fvl::cli

// `fvl predict`: run models online over a recorded drive and draw their predictions like the
// paper's Fig. 4 (online/video_input.hpp, online/pictures.hpp).
#include <algorithm>
#include <cstdio>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "command.hpp"
#include "options.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/data/store.hpp"
#include "fvl/models/baselines.hpp"
#include "fvl/models/ego_source.hpp"
#include "fvl/train/ego_train.hpp"
#include "fvl/online/video_input.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/train/checkpoint.hpp"

namespace fvl::cli {
namespace {

struct PredictOptions {
  DriveFiles files;
  std::vector<std::string> models;
  std::string out, video_file;
  std::string history = "window";
  bool early = false;
  bool png = true, video = true;
  int png_every = 1;
  int first = 0, last = 0;
  bool intermediate = false;
  int best_frames = 0;
  std::string ego = "auto", ego_model;
  // Without --detections or --store: fvl extract's pipeline into OUT/store first.
  std::string camera;
  DetectorCliOptions detector;
};

namespace fs = std::filesystem;

// The pretrained models shipped for KITTI's camera (scripts/train-kitti-models.sh), the paper's
// Fig. 4 pair when the car's ego-motion is known (the best model and Conv1D), else the two
// models that need none.
std::vector<std::string> default_models(const PredictOptions& o) {
  const fs::path dir = models_dir() / "kitti";
  bool ego = !o.files.poses.empty();
  if (!o.files.store.empty()) {
    const TrackSet set = read_track_store(o.files.store);
    ego = !set.tracks.empty() && std::all_of(set.tracks.begin(), set.tracks.end(), [](const Track& t) { return t.has_ego(); });
  }
  std::vector<std::string> names = ego ? std::vector<std::string>{"rnn-ed-xoe", "conv1d"}
                                       : std::vector<std::string>{"rnn-ed-xo", "rnn-ed-x"};
  std::vector<std::string> files;
  for (const auto& n : names) {
    const fs::path f = dir / (n + ".pt");
    if (!fs::exists(f))
      throw InputError(f.string(), "no --model given, and the pretrained model is missing (FVL_MODELS_DIR sets "
                                   "where they are; scripts/train-kitti-models.sh trains them)");
    files.push_back(f.string());
  }
  std::printf("no --model: the pretrained models for KITTI's camera (1242 x 375, fx 721.5, 1.65 m above the road), "
              "%s\n  %s\n",
              ego ? "with ego-motion" : "without ego-motion (no --poses)",
              fmt::format("{}", fmt::join(files, "\n  ")).c_str());
  return files;
}

std::shared_ptr<Predictor> model_of(const std::string& name) {
  if (name == "linear") return std::make_shared<LinearBaseline>();
  if (name == "constaccel") return std::make_shared<ConstAccelBaseline>();
  return std::shared_ptr<Predictor>(load_predictor(name));
}

// No boxes given: the video goes through fvl extract's pipeline with its defaults (the detector,
// SORT, DIS flow and O_t, the visual odometry for the ego poses) into OUT/store, which the
// prediction then reads, and which is kept for fvl eval or another fvl predict --store.
void extract_first(PredictOptions& o) {
  if (!o.files.poses.empty())
    throw InputError("--poses", "needs --detections (or --store): without them the video is extracted here with "
                                "visual odometry; for the car's own odometry run fvl extract --odometry, then --store");
  perception::VideoInput v;
  v.frames = o.files.frames;
  v.name = o.files.video.empty() ? perception::default_video_name(v.frames) : o.files.video;
  if (!o.camera.empty()) v.camera = o.camera;
  if (o.files.fps > 0) v.fps = o.files.fps;
  perception::ExtractOptions options;
  options.detector = o.detector.resolve("--detector");
  const fs::path store = fs::path(o.out) / "store";
  std::printf("no --detections or --store: detecting, tracking and extracting %s into %s first (fvl extract's "
              "pipeline: %s, SORT, DIS flow, visual odometry%s)\n",
              v.name.c_str(), store.c_str(), options.detector->model.filename().c_str(),
              o.camera.empty() ? "; no --camera: an 80 deg field of view 1.5 m above the road" : "");
  const auto outcomes = perception::run_extraction({v}, options, store, 1, /*replace=*/true, "");
  const perception::VideoOutcome& r = outcomes.front();
  if (r.status == perception::VideoOutcome::Failed) throw InputError(v.name, "extraction failed: " + r.message);
  std::printf("  %s\n", r.message.c_str());
  o.files.store = store;
  o.files.video = v.name;
}

void run(PredictOptions o) {
  if (!o.files.store.empty() && !is_track_store(o.files.store))
    throw InputError(o.files.store.string(), "--store: not a track store (no store.json)");
  if (o.files.frames.empty() == o.video_file.empty())
    throw InputError("fvl predict", "give either --frames DIR or --video FILE");
  if (!o.video_file.empty()) {
    if (!perception::is_video_file(o.video_file))
      throw InputError(o.video_file, "--video takes a video file (a folder of frames: --frames)");
    o.files.frames = o.video_file;
  } else if (perception::is_video_file(o.files.frames)) {
    throw InputError(o.files.frames.string(), "--frames takes a folder of images (a video file: --video)");
  }
  const OutputLock lock(o.out);
  if (o.files.store.empty() && o.files.detections.empty()) extract_first(o);
  if (o.models.empty()) o.models = default_models(o);
  std::vector<std::shared_ptr<Predictor>> models;
  for (const auto& m : o.models) models.push_back(model_of(m));
  PictureOptions po;
  // E of the -E models: a recorded drive has no plan, so by default E is predicted from the past
  // poses, by --ego-model or else by constant velocity and yaw rate (on the real KITTI videos'
  // visual odometry it beat the Ego-GRU trained on the simulator's true poses, README); planned =
  // the recorded future poses (an oracle).
  const bool reads_e = std::any_of(models.begin(), models.end(), [](const auto& m) { return m->uses_planned_ego(); });
  const std::string ego_file = o.ego_model.empty() ? kConstantVelocityEgoName : o.ego_model;
  po.ego = o.ego == "auto" ? EgoSource::Predicted : parse_ego_source(o.ego, "--ego");
  if (po.ego == EgoSource::Predicted) po.ego_model = load_ego_predictor(ego_file);
  if (reads_e) {
    if (po.ego == EgoSource::Predicted)
      std::printf("future ego-motion E: predicted from the past poses by %s (%s)\n",
                  po.ego_model->name().c_str(), ego_file.c_str());
    else if (po.ego == EgoSource::Planned)
      std::printf("future ego-motion E: planned = the recorded future poses (an oracle: a car without a planner has "
                  "no such plan)\n");
    else
      std::printf("future ego-motion E: none (zeros: the -E models predict as if the car stood still)\n");
  }
  po.out = o.out;
  po.history = parse_history_mode(o.history);
  po.warm_up = o.early ? WarmUp::Early : WarmUp::Wait;
  po.png = o.png;
  po.video = o.video;
  po.png_every = o.png_every;
  po.first = o.first;
  po.last = o.last;
  po.style.intermediate_boxes = o.intermediate;
  po.best_frames = o.best_frames;
  const auto r = predict_drive(o.files, models, po);
  std::printf("drew %d frames, %lld predictions\n", r.frames, static_cast<long long>(r.predictions));
  if (!r.pngs.empty()) std::printf("  frames:      %s (%zu PNGs)\n", r.pngs.front().parent_path().c_str(), r.pngs.size());
  if (!r.video.empty()) std::printf("  video:       %s (%s)\n", r.video.c_str(), r.codec.c_str());
  std::printf("  predictions: %s\n", r.csv.c_str());
  for (const auto& [frame, png] : r.best) std::printf("  best frame %d: %s\n", frame, png.c_str());
  if (r.showcase_frame)
    std::printf("  the frame that shows the most: %d%s%s\n", r.showcase_frame, r.showcase_png.empty() ? "" : ", ",
                r.showcase_png.c_str());
}

RegisterCommand reg(60, [](CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "predict", "Predict future boxes online over a drive and draw them (past trail, each model's future, the truth)");
  static PredictOptions o;
  cmd->add_option("--frames", o.files.frames, "Folder of the camera frames (000001.png ...: frame numbers as in the "
                                             "detection file)");
  cmd->add_option("--video", o.video_file, "Or a video file (MP4, AVI, ...; frames numbered 1, 2, ... as fvl detect "
                                          "--video numbers them)");
  cmd->add_option("--detections", o.files.detections,
                  "Boxes, MOT text (frame,id,x,y,w,h,...) or KITTI detector output: with track ids (gt.txt, a "
                  "tracker's output) or without (id -1: tracked here with SORT). Without --detections or --store the "
                  "video is extracted first into OUT/store with fvl extract's pipeline (--detector, SORT, DIS flow, "
                  "visual odometry with --camera)");
  cmd->add_option("--store", o.files.store,
                  "Or a track store (fvl extract --out): its tracks, O_t and ego poses as extracted, each track's "
                  "later boxes drawn as its true future; --video-name picks the video when it holds several");
  cmd->add_option("--model", o.models,
                  "A checkpoint (file or run folder), or linear / constaccel; repeat to compare models, each in its "
                  "own colour (default: the pretrained KITTI-camera models of models/kitti, RNN-ED-XOE and Conv1D "
                  "with ego poses, else RNN-ED-XO and -X)");
  cmd->add_option("--out", o.out, "Output folder: frames/*.png, <video>.mp4, predictions.csv")->required();
  cmd->add_option("--truth", o.files.truth, "True boxes with track ids (MOT), drawn as the true future");
  cmd->add_option("--poses", o.files.poses,
                  "Ego poses of the camera car ('frame yaw x z' lines, e.g. ego_poses.txt, or KITTI oxts); needed "
                  "by -E models and Conv1D");
  cmd->add_option("--video-name", o.files.video, "Name in captions and of the video file (default: the folder's)");
  cmd->add_option("--camera", o.camera,
                  "Without --detections or --store: the camera (camera.json or KITTI calib) for the visual odometry "
                  "of the extraction run first");
  add_detector_options(cmd, o.detector, "--detector", "det-");
  cmd->add_option("--fps", o.files.fps, "Frame rate (0: the video file's, else 10)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--history", o.history, "RNN-ED encoder history: window (exactly the offline tau-frame "
                                          "window, the paper's model) or streaming (one state per track, cheaper, "
                                          "drifts from the window model: fvl eval --online-drift)")
      ->check(CLI::IsMember({"streaming", "window"}))
      ->capture_default_str();
  cmd->add_option("--ego", o.ego,
                  "Future ego-motion E of the -E models: auto = predicted (from the past poses, by --ego-model, else "
                  "by constant velocity and yaw rate), planned (the recorded future poses: an oracle), none (zeros). "
                  "Printed, and in the legend")
      ->check(CLI::IsMember({"auto", "planned", "predicted", "none"}))
      ->capture_default_str();
  cmd->add_option("--ego-model", o.ego_model, "The ego-motion predictor for --ego predicted: a checkpoint or run folder (fvl train --model ego), or constvel (constant velocity and yaw rate)");
  cmd->add_flag("--early", o.early, "Also predict for tracks seen fewer than tau frames (drawn thinner)");
  cmd->add_option("--first", o.first, "First frame to draw (0: the first with a box)");
  cmd->add_option("--last", o.last, "Last frame to draw (0: the last with a box)");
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
}  // namespace fvl::cli

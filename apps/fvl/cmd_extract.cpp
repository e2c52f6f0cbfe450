// fvl extract: dashcam frames + detections -> training-ready tracks in a track store.
#include <fmt/format.h>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/shard.hpp"
#include "fvl/data/store.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/pipeline/extract.hpp"
#include "options.hpp"
#include "wording.hpp"

namespace cmd_extract {
namespace {

struct Args {
  std::string frames, video, detections, odometry, camera, flow_dir, videos, out, name, split_from;
  int jobs = 1;
  double fps = 0;
  fvl::cli::DetectorCliOptions detector;
  bool detect = false;
  double train_fraction = 0.7;
  unsigned split_seed = 0;
  bool replace = false, no_backfill = false;
  std::string flow = "dis", ego = "auto", shard, vo_method = "klt-plane";
  fvl::perception::ExtractOptions opt;
};

/// Splits are by video and fixed before extraction, so a re-run that skips finished videos, or a
/// --jobs order, never moves a video to the other side.
void assign_splits(const Args& a, std::vector<fvl::perception::VideoInput>& videos) {
  if (!a.split_from.empty()) {
    const fvl::TrackSet from = fvl::read_track_store(a.split_from);
    for (auto& v : videos) {
      const fvl::VideoInfo* info = from.find_video(v.name);
      if (!info)
        throw fvl::InputError(a.split_from, fmt::format("--split-from: this store has no video '{}'", v.name));
      v.split = info->split;
    }
    return;
  }
  if (a.train_fraction <= 0) return;  // 0: leave the split to the user (fvl train/eval --split all)
  fvl::TrackSet names;
  for (const auto& v : videos) names.videos.push_back({v.name, 1, 1, 10.0, "extract", fvl::Split::Unassigned});
  fvl::split_by_video(names, a.train_fraction, a.split_seed);
  for (std::size_t i = 0; i < videos.size(); ++i) videos[i].split = names.videos[i].split;
}

void run(Args& a) {
  using namespace fvl::perception;
  a.opt.flow.method = parse_flow_method(a.flow);
  a.opt.ego = parse_ego_source(a.ego);
  a.opt.vo = parse_vo_method(a.vo_method, a.opt.vo, "--vo-method");
  a.opt.backfill = !a.no_backfill;
  std::vector<VideoInput> videos;
  // Detections from a file, or from the detector (--detector, or no --detections for one video).
  const bool detect = a.detect || !a.detector.model.empty() || (a.videos.empty() && a.detections.empty());
  if (detect && !a.detections.empty())
    throw fvl::InputError("--detector", "give either --detections FILE or a detector, not both");
  if (detect) a.opt.detector = a.detector.resolve("--detector");
  if (!a.videos.empty()) {
    if (!a.frames.empty() || !a.video.empty() || !a.detections.empty())
      throw fvl::InputError("--videos", "give either --videos or --frames/--video/--detections, not both");
    videos = discover_videos(a.videos);
  } else {
    if (a.frames.empty() == a.video.empty())
      throw fvl::InputError("fvl extract", "needs --frames DIR or --video FILE (one video), or --videos (many)");
    if (!a.video.empty() && !is_video_file(a.video))
      throw fvl::InputError(a.video, "--video takes a video file (a folder of frames: --frames)");
    if (!a.frames.empty() && is_video_file(a.frames))
      throw fvl::InputError(a.frames, "--frames takes a folder of images (a video file: --video)");
    VideoInput v;
    v.frames = a.frames.empty() ? a.video : a.frames;
    v.detections = a.detections;
    v.name = a.name.empty() ? fvl::perception::default_video_name(v.frames) : a.name;
    if (!a.odometry.empty()) v.odometry = a.odometry;
    if (!a.camera.empty()) v.camera = a.camera;
    if (!a.flow_dir.empty()) v.flow_dir = a.flow_dir;
    videos.push_back(v);
  }
  if (a.fps > 0)
    for (auto& v : videos) v.fps = a.fps;
  assign_splits(a, videos);
  // Sharded after the split, which is drawn over all the videos, so every shard agrees on it.
  const fvl::Shard shard = fvl::resolve_shard(a.shard);
  if (shard.sharded()) {
    if (a.videos.empty()) throw fvl::InputError(shard.source, "sharding takes --videos (one video is one shard)");
    std::vector<VideoInput> mine;
    for (std::size_t i = 0; i < videos.size(); ++i)
      if (shard.takes(i)) mine.push_back(std::move(videos[i]));
    fmt::print("shard {}/{} (from {}): {} of {} videos (the sorted list's numbers {} + {} k)\n", shard.index,
               shard.count, shard.source, mine.size(), videos.size(), shard.index, shard.count);
    videos = std::move(mine);
  }
  const auto outcomes =
      fvl::pipeline::run_extraction(videos, a.opt, a.out, a.jobs, a.replace, shard.sharded() ? shard.tag() : "");
  int failed = 0, done = 0, skipped = 0, frames = 0;
  fvl::pipeline::StageSeconds stages;
  using fvl::pipeline::VideoOutcome;
  for (const auto& o : outcomes) {
    if (o.status == VideoOutcome::Done) stages += o.stages, frames += o.frames;
    const char* s = o.status == VideoOutcome::Done ? "done" : o.status == VideoOutcome::Skipped ? "skipped" : "FAILED";
    fmt::print("{:<24} {:<8} {:>7.1f}s  {}\n", o.name, s, o.seconds, fvl::cli::cli_wording(o.message));
    failed += o.status == VideoOutcome::Failed;
    done += o.status == VideoOutcome::Done;
    skipped += o.status == VideoOutcome::Skipped;
  }
  fmt::print("{} videos: {} extracted, {} already in {}, {} failed\n", outcomes.size(), done, skipped, a.out, failed);
  // Per stage, on one video's thread (with --jobs J, J videos run at once).
  if (frames > 0) fmt::print("speed per stage: {}\n", fvl::pipeline::stage_speed_summary(stages, frames));
  if (failed) throw fvl::InputError("fvl extract", fmt::format("{} of {} videos failed (listed above)", failed, outcomes.size()));
}

fvl::cli::RegisterCommand reg(40, [](CLI::App& app) {
  auto a = std::make_shared<Args>();
  auto* c = app.add_subcommand(
      "extract",
      "Frames + detections -> SORT tracks, dense flow O_t, ego poses -> track store.\n"
      "One video: --frames DIR or --video FILE, with --detections FILE or a detector (YOLOX-Nano by default);\n"
      "many: --videos DIR of <video>/{frames/, detections.txt, [odometry.txt|can.csv], [camera.json], [flow/*.flo]}\n"
      "as the simulator writes them.");
  c->add_option("--frames", a->frames, "Folder of the video's images, in name order");
  c->add_option("--video", a->video, "Video file (MP4, AVI, ...; OpenCV VideoCapture), frames numbered 1, 2, ...");
  c->add_option("--fps", a->fps, "Frame rate (default: the video file's, else the camera file's, else 10)")
      ->check(CLI::NonNegativeNumber);
  c->add_option("--detections", a->detections,
                "Detections: MOT Challenge or KITTI-detector text (without it, one video is run through the detector)");
  add_detector_options(c, a->detector, "--detector", "det-");
  c->add_flag("--detect", a->detect, "Run the detector (--detector, default YOLOX-Nano) also in --videos mode");
  c->add_option("--odometry", a->odometry, "Ego poses: pose file (3x4/4x4/TUM), CAN CSV (speed, yaw rate) or KITTI oxts");
  c->add_option("--camera", a->camera, "camera.json or KITTI calib (default: 80 deg horizontal FOV, 1.5 m height)");
  c->add_option("--flow-dir", a->flow_dir,
                "Precomputed flow (FlowNet2, RAFT): <frame stem>.flo is the map of frame t, the motion from frame t-1 "
                "to frame t on frame t's pixels, e.g. -flow(frame t, frame t-1); the first frame's file is not read");
  c->add_option("--video-name", a->name, "Name of the video in the store (default: the frames folder's name)");
  c->add_option("--videos", a->videos, "Folder of video folders (multi-video mode)");
  c->add_option("--out", a->out, "Track store folder (created; videos already in it are skipped)")->required();
  c->add_option("--jobs", a->jobs, "Videos processed in parallel")->check(CLI::PositiveNumber);
  c->add_option("--split-from", a->split_from,
                "Take each video's train/test split from this track store (e.g. the simulator's OUT/store)");
  c->add_option("--train-fraction", a->train_fraction,
                "Otherwise: this share of the videos, drawn with --split-seed, is for training, the rest for "
                "testing (the paper: 0.7; 0 leaves them unassigned)")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  c->add_option("--split-seed", a->split_seed, "Seed of the train/test draw")->capture_default_str();
  c->add_flag("--replace", a->replace, "Re-extract videos already in the store");
  c->add_option("--shard", a->shard,
                "With --videos: take shard I of N, every Nth video of the sorted list from the Ith (I/N; N alone "
                "or nothing: the index, and count, from SLURM_ARRAY_TASK_ID, RANK, SLURM_PROCID or "
                "JOB_COMPLETION_INDEX). Shards write one --out store, each its own store.shard-I-of-N.json");
  c->add_option("--flow", a->flow, "Dense flow: dis, farneback, tvl1")->capture_default_str();
  c->add_option("--dis-preset", a->opt.flow.dis_preset, "DIS preset: ultrafast, fast, medium")->capture_default_str();
  c->add_option("--flow-scale", a->opt.flow.scale, "Compute flow on images resized by this factor (speed)")->capture_default_str();
  c->add_option("--roi-context", a->opt.roi.context,
                "ROI expansion about the box, so O_t sees the vehicle against its background (1.2: the authors' code)")
      ->capture_default_str();
  c->add_option("--ego", a->ego, "Ego poses from: auto (odometry if given, else VO), odometry, vo, none")->capture_default_str();
  c->add_option("--vo-method", a->vo_method,
                "Visual odometry: klt-plane (KLT tracks, road plane fitted over frames), klt-homography, orb-plane, "
                "orb-homography (the first version), flow-plane, flow-homography (corners followed through the dense flow "
                "already computed for O_t); docs/METHODS.md, visual odometry")
      ->capture_default_str();
  c->add_option("--camera-height", a->opt.vo.camera_height_m, "Camera height above the road, m (VO scale), without --camera")
      ->capture_default_str();
  c->add_option("--iou-threshold", a->opt.sort.iou_threshold, "SORT: IoU a match needs")->capture_default_str();
  c->add_option("--min-hits", a->opt.sort.min_hits, "SORT: matched frames before a track is reported")->capture_default_str();
  c->add_option("--max-age", a->opt.sort.max_age, "SORT: frames a track survives without a match")->capture_default_str();
  c->add_option("--min-score", a->opt.sort.min_score, "Ignore detections scoring below this");
  c->add_flag("--no-backfill", a->no_backfill, "Store SORT's online output only (drop the tentative first frames)");
  c->add_option("--min-track-frames", a->opt.min_track_frames, "Shorter tracks are not stored")->capture_default_str();
  c->add_option("--fill-gaps", a->opt.fill_gaps,
                "Fill up to this many frames a track missed by interpolating its box (0: keep the gaps)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  c->callback([a] { run(*a); });
});

}  // namespace
}  // namespace cmd_extract

// fvl simulate: the built-in synthetic egocentric intersection world (sim/simulator.hpp).
#include <cstdio>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/sim/simulator.hpp"

namespace cmd_simulate {
namespace {

struct Options {
  fvl::sim::SimSettings settings;
  std::string out, config, camera, shard;
  bool no_render = false, no_stats = false, write_motion = false, video = false;
};

void run(const Options& o, const CLI::App& app) {
  fvl::sim::SimSettings s;
  if (!o.config.empty()) {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(fvl::read_file(o.config));
    } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for 1e400
      throw fvl::InputError(o.config, std::string("not valid JSON: ") + e.what());
    }
    // simulation.json's "settings" block works as a config too.
    if (j.contains("settings") && j.contains("format")) j = j["settings"];
    s.update_from_json(j, o.config);
  }
  // Options given on the command line override the config file.
  auto given = [&](const char* name) { return app.count(name) > 0; };
  const fvl::sim::SimSettings& c = o.settings;
  if (given("--videos")) s.videos = c.videos;
  if (given("--seed")) s.seed = c.seed;
  if (given("--min-seconds")) s.scenario.min_seconds = c.scenario.min_seconds;
  if (given("--max-seconds")) s.scenario.max_seconds = c.scenario.max_seconds;
  if (given("--traffic")) s.scenario.traffic_density = c.scenario.traffic_density;
  if (given("--det-jitter")) s.noise.jitter = c.noise.jitter;
  if (given("--det-miss")) s.noise.miss = c.noise.miss;
  if (given("--det-false-positives")) s.noise.false_positives = c.noise.false_positives;
  if (given("--min-box-height")) s.visibility.min_height = c.visibility.min_height;
  if (given("--min-visible")) s.visibility.min_visible = c.visibility.min_visible;
  if (given("--width")) s.scenario.camera.width = c.scenario.camera.width;
  if (given("--jpeg")) s.jpeg_quality = c.jpeg_quality;
  if (given("--height")) s.scenario.camera.height = c.scenario.camera.height;
  if (given("--render-videos")) s.render_videos = c.render_videos;
  if (given("--train-fraction")) s.train_fraction = c.train_fraction;
  if (!o.camera.empty()) {
    // A real camera: its image size, intrinsics and mount, so that models trained on this world
    // read the user's boxes in the same normalised units (a KITTI calib or a camera.json).
    // A KITTI calib has no image size: --width/--height, or KITTI's usual 1242 x 375.
    const bool sized = given("--width") && given("--height");
    fvl::perception::CameraInfo cam = fvl::perception::read_camera(o.camera, sized ? c.scenario.camera.width : 0,
                                                                   sized ? c.scenario.camera.height : 0);
    if (cam.camera.width <= 0 || cam.camera.height <= 0) {
      cam.camera.width = 1242;
      cam.camera.height = 375;
      std::printf("%s gives no image size: 1242 x 375 (KITTI's; --width and --height set another)\n",
                  o.camera.c_str());
    }
    fvl::sim::CameraRigSpec& rig = s.scenario.camera;
    rig.width = cam.camera.width;
    rig.height = cam.camera.height;
    rig.fx = cam.camera.fx;
    rig.fy = cam.camera.fy;
    rig.cx = cam.camera.cx;
    rig.cy = cam.camera.cy;
    rig.horizontal_fov_deg = cam.camera.horizontal_fov_deg();
    rig.fps = cam.fps;
    rig.height_m = cam.height_m;
    rig.pitch_deg = cam.pitch_deg;
    std::printf("camera from %s: %d x %d, fx %.1f fy %.1f, principal point (%.1f, %.1f), %.2f m above the road, "
                "pitch %.1f deg\n",
                cam.source.c_str(), rig.width, rig.height, rig.fx, rig.fy, rig.cx, rig.cy, rig.height_m, rig.pitch_deg);
  }
  if (o.no_render) s.render = false;
  if (o.write_motion) s.write_motion = true;
  if (o.video) s.write_video = true;
  if (o.no_stats) s.stats = false;
  s.jobs = c.jobs > 0 ? c.jobs : fvl::cli::global_options().threads;
  s.validate(o.config.empty() ? "simulate" : o.config);
  const fvl::Shard shard = fvl::resolve_shard(o.shard);
  if (shard.sharded())
    std::printf("shard %d/%d (from %s): videos %d + %d k of %d\n", shard.index, shard.count, shard.source.c_str(),
                shard.index, shard.count, s.videos);
  const auto report = fvl::sim::simulate_set(s, o.out, shard);
  if (!report.started_over.empty())
    std::printf("%s was written with other settings: simulated anew\n", report.started_over.c_str());
  if (report.reused > 0)
    std::printf("%lld already done by an earlier run of the same settings: kept\n",
                static_cast<long long>(report.reused));
  std::fputs(report.stats_text.c_str(), stdout);
  std::printf("simulated %d videos, %lld frames, %lld tracks, %lld boxes in %.1f s (%.0f frames/s)%s\n", shard.sharded() ? static_cast<int>(report.videos) : s.videos,
              static_cast<long long>(report.frames), static_cast<long long>(report.tracks),
              static_cast<long long>(report.boxes), report.seconds, report.frames / std::max(report.seconds, 1e-9),
              report.rendered_frames > 0
                  ? fmt::format("; rendering+encoding {} frames {:.1f} s ({:.1f} ms/frame, summed over jobs)",
                                report.rendered_frames, report.render_seconds,
                                1000 * report.render_seconds / static_cast<double>(report.rendered_frames))
                             .c_str()
                       : "");
  std::printf("wrote %s/store (track store), %s/%s%s\n", o.out.c_str(), o.out.c_str(),
              shard.sharded() ? ("simulation." + shard.tag() + ".json").c_str() : "simulation.json",
              report.rendered_frames > 0 ? (", " + o.out + "/videos/").c_str() : "");
}

fvl::cli::RegisterCommand reg(20, [](CLI::App& app) {
  auto o = std::make_shared<Options>();
  auto* cmd = app.add_subcommand("simulate",
                                 "Generate HEV-I-like data: first-person videos of a car driving through road "
                                 "intersections, with true boxes, ego-motion, flow features and noisy detections");
  fvl::sim::SimSettings& s = o->settings;
  cmd->add_option("--out", o->out, "Output folder (store/, videos/, stats/, simulation.json)")->required();
  cmd->add_option("--videos", s.videos, "Number of videos (HEV-I has 230)")->check(CLI::PositiveNumber);
  cmd->add_option("--seed", s.seed, "Random seed: the same seed gives the same data");
  cmd->add_option("--min-seconds", s.scenario.min_seconds, "Shortest video, seconds");
  cmd->add_option("--max-seconds", s.scenario.max_seconds, "Longest video, seconds");
  cmd->add_option("--train-fraction", s.train_fraction,
                  "Share of the videos on the train side of the split (default 0.7; 1: a training set only)");
  cmd->add_option("--traffic", s.scenario.traffic_density, "Traffic density factor (1 = default)");
  cmd->add_option("--det-jitter", s.noise.jitter, "Detection box noise, fraction of the box size (default 0.04)");
  cmd->add_option("--det-miss", s.noise.miss, "Probability that a true box is not detected (default 0.08)");
  cmd->add_option("--det-false-positives", s.noise.false_positives, "Mean false detections per frame (default 0.15)");
  cmd->add_option("--min-box-height", s.visibility.min_height, "Drop boxes lower than this, pixels (default 16)");
  cmd->add_option("--min-visible", s.visibility.min_visible, "Drop boxes less visible than this fraction (default 0.3)");
  cmd->add_option("--width", s.scenario.camera.width, "Image width (default 1280)");
  cmd->add_option("--height", s.scenario.camera.height, "Image height (default 640)");
  cmd->add_option("--camera", o->camera,
                  "Render for a real camera: a KITTI calib file (P2; 1.65 m above the road) or a camera.json "
                  "(fx, fy, cx, cy, width, height, camera_height_m, pitch_deg): its image size, intrinsics and "
                  "mount replace the built-in camera")
      ->check(CLI::ExistingFile);
  cmd->add_option("--config", o->config, "JSON file of settings (keys as in simulation.json's \"settings\")");
  cmd->add_flag("--no-render", o->no_render, "Only the track store (fast): no frames, detections or per-video files");
  cmd->add_option("--render-videos", s.render_videos,
                  "Render frames and per-video files for the first K videos only; the store has all (default: all)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--write-motion", o->write_motion, "Also write the true dense motion field per frame (.flo)");
  cmd->add_flag("--video", o->video, "Also write each video as a video file");
  cmd->add_option("--jpeg", s.jpeg_quality,
                  "Write the frames as JPEG of this quality (1-100; 95 keeps the flow features within 1% of "
                  "PNG's, docs/RESULTS.md) instead of lossless PNG: a quarter of the disk and faster to read")
      ->check(CLI::Range(1, 100));
  cmd->add_flag("--no-stats", o->no_stats, "Skip the dataset statistics");
  cmd->add_option("--shard", o->shard,
                  "Simulate shard I of N only: videos I, I+N, I+2N, ... (I/N; N alone or nothing: from "
                  "SLURM_ARRAY_TASK_ID, RANK, SLURM_PROCID or JOB_COMPLETION_INDEX). Shards share one --out; "
                  "a re-run skips the videos already in the store");
  cmd->add_option("--jobs", s.jobs, "Videos simulated in parallel (default: --threads, or all cores)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([o, cmd] { run(*o, *cmd); });
}) ;

}  // namespace
}  // namespace cmd_simulate

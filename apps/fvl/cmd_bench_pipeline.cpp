// `fvl bench pipeline`: the in-car assistant end to end on real KITTI video (1242 x 375, the
// residential-268 of the data folder), YOLOX-Nano, SORT, DIS flow and O_t, visual odometry, RNN-ED-XOE and
// Conv1D predicted for every track. In one invocation, on the same frames: the stages one after
// another on one thread; the concurrent pipeline as fast as it goes; and the concurrent pipeline
// fed at the video's frame rate as a camera would (the latency a driver gets, and the frames
// dropped). Frames per second end to end, and the latency from a frame's arrival to its
// predictions (p50, p95, max). A benchmark: it prints figures, it asserts nothing.
#include <cstdio>

#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "predict_options.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/threads.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/pipeline/predict.hpp"
#include "fvl/pipeline/run.hpp"

namespace fvl::cli {
namespace cmd_bench_pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct PipelineBenchOptions {
  std::string frames;
  int count = 0;  ///< frames used (0: all)
  PerceptionCli perception;
  ModelChoice models;
  std::string json_path;
  bool realtime = true, sequential = true;
};

// The first `n` frames of a folder, linked into `dir`.
fs::path first_frames(const fs::path& from, int n, const fs::path& dir) {
  fs::create_directories(dir);
  const auto list = perception::list_frames(from);
  for (std::size_t i = 0; i < list.files.size() && (n <= 0 || static_cast<int>(i) < n); ++i)
    fs::create_symlink(fs::absolute(list.files[i]), dir / list.files[i].filename());
  return dir;
}

struct Case {
  std::string name;
  pipeline::RunStats stats;
  pipeline::StageSeconds stages;
};

Case time_case(const std::string& name, const perception::VideoInput& input, pipeline::PerceptionOptions po,
               const pipeline::PredictOptions& predict) {
  pipeline::LivePerception in(input, po);
  pipeline::Predictors predictors(predict, in.video());
  Progress bar(name, in.frame_count().value_or(0), "frames");
  const pipeline::RunStats stats = pipeline::run(in, &predictors, {}, &bar);
  bar.finish();
  return {name, stats, in.seconds()};
}

void run(PipelineBenchOptions& o) {
  const fs::path raw = data_dir() / "kitti-raw" / "residential-268";
  if (o.frames.empty()) {
    if (data_dir().empty() || !fs::exists(raw / "image_02")) {
      std::printf("fvl bench pipeline: skipped: %s (or --frames DIR for your own)\n",
                  missing_data_hint("kitti-raw/residential-268").c_str());
      return;
    }
    o.frames = (raw / "image_02").string();
    if (o.perception.camera.empty()) o.perception.camera = (raw / "calib.txt").string();
  }
  if (!fs::exists(o.frames)) throw InputError(o.frames, "--frames: no such folder or video file");
  const fs::path work = fs::temp_directory_path() / fmt::format("fvl-bench-pipeline-{}", ::getpid());
  fs::remove_all(work);
  perception::VideoInput input;
  input.name = perception::default_video_name(o.frames);
  input.frames = o.count > 0 ? first_frames(o.frames, o.count, work / "frames") : fs::path(o.frames);
  if (!o.perception.camera.empty()) input.camera = o.perception.camera;
  const pipeline::PredictOptions predict = [&] {
    pipeline::PredictOptions p = resolve_models(o.models, /*ego_known=*/true, stdout);
    p.max_gap = o.perception.extract.fill_gaps;
    return p;
  }();
  pipeline::PerceptionOptions po;
  po.extract = resolve_perception(o.perception, /*detect=*/true);
  po.keep_tracks = false;
  po.plan_frames = pipeline::longest_future(predict.models);
  std::printf("fvl bench pipeline: %s, %s, models", input.frames.c_str(), po.extract.detector->model.filename().c_str());
  for (const auto& m : predict.models) std::printf(" %s", m->name().c_str());
  std::printf("; %d compute threads, OpenCV as fvl --threads sets it\n", compute_threads());

  std::vector<Case> cases;
  if (o.sequential) {
    po.concurrent = false;
    cases.push_back(time_case("one stage after another", input, po, predict));
  }
  po.concurrent = true;
  cases.push_back(time_case("concurrent stages", input, po, predict));
  if (o.realtime) {
    po.source.realtime = true;
    cases.push_back(time_case("concurrent, fed at the frame rate", input, po, predict));
  }
  std::printf("\n%-36s %8s %12s %9s %9s %9s %8s\n", "", "frames", "frames/s", "p50 ms", "p95 ms", "max ms", "dropped");
  for (const Case& c : cases)
    std::printf("%-36s %8d %12.1f %9.0f %9.0f %9.0f %8d\n", c.name.c_str(), c.stats.frames, c.stats.fps(),
                1000 * c.stats.latency_p50, 1000 * c.stats.latency_p95, 1000 * c.stats.latency_max, c.stats.dropped);
  std::printf("\nper stage (frames/s of each stage's own time):\n");
  for (const Case& c : cases)
    std::printf("  %-34s %s\n", c.name.c_str(), pipeline::stage_speed_summary(c.stages, c.stats.frames).c_str());
  if (!o.json_path.empty()) {
    json j = json::array();
    for (const Case& c : cases)
      j.push_back({{"case", c.name},
                   {"frames", c.stats.frames},
                   {"fps", c.stats.fps()},
                   {"latency_p50_ms", 1000 * c.stats.latency_p50},
                   {"latency_p95_ms", 1000 * c.stats.latency_p95},
                   {"latency_max_ms", 1000 * c.stats.latency_max},
                   {"dropped", c.stats.dropped},
                   {"stage_seconds",
                    {{"detect", c.stages.detect}, {"read", c.stages.read}, {"track", c.stages.track},
                     {"flow", c.stages.flow}, {"pool", c.stages.pool}, {"vo", c.stages.vo}}}});
    write_file_atomic(o.json_path, json{{"benchmark", "pipeline"}, {"frames", o.frames}, {"cases", j}}.dump(2) + "\n");
  }
  fs::remove_all(work);
}

// After `fvl bench` (order 90) has registered: a further subcommand of it.
RegisterCommand reg(93, [](CLI::App& app) {
  CLI::App* bench = bench_command(app);
  static PipelineBenchOptions o;
  o.perception = PerceptionCli::live();
  auto* sub = bench->add_subcommand("pipeline",
                                    "The live pipeline end to end (detector, SORT, flow, VO, RNN-ED-XOE and Conv1D): "
                                    "frames/s and latency, one stage after another, concurrent, and at the frame rate");
  sub->add_option("--frames", o.frames, "Frames (default: the real KITTI residential-268 of the data folder, docs/DATA.md)");
  sub->add_option("--count", o.count, "Use the first N frames (0: all)")->check(CLI::NonNegativeNumber);
  sub->add_flag("!--no-realtime", o.realtime, "Leave out the run fed at the frame rate");
  sub->add_flag("!--no-sequential", o.sequential, "Leave out the one-stage-after-another run");
  sub->add_option("--json", o.json_path, "Also write the figures as JSON");
  add_model_options(sub, o.models);
  add_perception_options(sub, o.perception);
  sub->callback([] { run(o); });
});

}  // namespace
}  // namespace cmd_bench_pipeline
}  // namespace fvl::cli

// `fvl bench extract`: the feature extraction's speed per stage (detector, frame decoding, SORT,
// dense flow, O_t pooling, visual odometry), in frames per second, on the two settings the
// project's goal names: real KITTI video (1242 x 375, the data folder's) with the detector, and a
// simulated 1280 x 640 video from its detection file. Each --flow setting is timed on the same
// frames, side by side (the machine may be shared: compare within one run).
#include <cstdio>
#include <cstdlib>

#include <unistd.h>

#include <fmt/format.h>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/pipeline/extract.hpp"

namespace fvl::cli {
namespace cmd_bench_extract {
namespace {

namespace fs = std::filesystem;

struct ExtractBenchOptions {
  std::vector<std::string> flows{"dis-medium"};
  int frames = 60;
  std::string work;
};

// The first `n` frames of a folder, linked into `dir` (a shorter video to time).
fs::path first_frames(const fs::path& from, int n, const fs::path& dir) {
  fs::create_directories(dir);
  const auto list = perception::list_frames(from);
  for (std::size_t i = 0; i < list.files.size() && static_cast<int>(i) < n; ++i)
    fs::create_symlink(fs::absolute(list.files[i]), dir / list.files[i].filename());
  return dir;
}

void time_case(const char* title, perception::VideoInput input, perception::ExtractOptions options,
               const std::vector<std::string>& flows) {
  std::printf("%s\n", title);
  for (const auto& spec : flows) {
    options.flow = perception::parse_flow_spec(spec);
    const auto r = pipeline::extract_video(input, options, nullptr, /*concurrent=*/false);
    std::printf("  %-18s %d frames, %zu tracks: %s\n", spec.c_str(), r.frames, r.tracks.size(),
                pipeline::stage_speed_summary(r.seconds, r.frames).c_str());
  }
}

void run(const ExtractBenchOptions& o) {
  const fs::path work = o.work.empty() ? fs::temp_directory_path() / fmt::format("fvl-bench-extract-{}", ::getpid())
                                       : fs::path(o.work);
  fs::remove_all(work);
  fs::create_directories(work);
  std::printf("fvl bench extract: the first %d frames of each video, per stage in frames/s (wall clock, %s)\n", o.frames,
              "OpenCV's threads as fvl --threads sets them");
  // Real video, detector on: residential-268 of the data folder's kitti-raw (docs/DATA.md).
  const fs::path raw = data_dir() / "kitti-raw" / "residential-268";
  if (!data_dir().empty() && fs::exists(raw / "image_02")) {
    perception::VideoInput v;
    v.name = "residential-268";
    v.frames = first_frames(raw / "image_02", o.frames, work / "kitti");
    v.camera = raw / "calib.txt";
    perception::ExtractOptions options;
    perception::DetectorOptions d;
    d.model = default_detector_model();
    options.detector = d;
    time_case("KITTI residential-268, 1242 x 375: YOLOX-Nano + SORT + flow + VO (camera from calib.txt)", v, options,
              o.flows);
  } else {
    std::printf("KITTI: skipped: %s\n", missing_data_hint("kitti-raw/residential-268").c_str());
  }
  // Simulated video from its detection file, as `fvl demo` extracts it.
  const std::string self = fvl::program_path().string();
  const std::string cmd = fmt::format("'{}' --quiet simulate --videos 1 --seed 7 --min-seconds {} --max-seconds {} "
                                      "--no-stats --out '{}' > /dev/null",
                                      self, o.frames / 10.0 + 0.1, o.frames / 10.0 + 0.1, (work / "sim").string());
  if (std::system(cmd.c_str()) != 0) throw InputError("fvl bench extract", "the simulator failed: " + cmd);
  auto videos = perception::discover_videos(work / "sim" / "videos");
  if (videos.empty()) throw InputError((work / "sim" / "videos").string(), "the simulator wrote no video");
  const perception::ExtractOptions from_files;  // detections.txt, as fvl demo extracts
  time_case("simulated, 1280 x 640: detections.txt + SORT + flow, ego poses from odometry.txt (as fvl demo)",
            videos.front(), from_files, o.flows);
  if (o.work.empty()) fs::remove_all(work);
}

// After `fvl bench` (order 90) has registered: a further subcommand of it.
RegisterCommand reg(92, [](CLI::App& app) {
  CLI::App* bench = bench_command(app);
  static ExtractBenchOptions o;
  auto* sub = bench->add_subcommand("extract", "Feature extraction frames/s per stage: real KITTI video with the "
                                               "detector, and simulated 1280 x 640 video from detection files");
  sub->add_option("--flow", o.flows, "Flow settings to time side by side (dis-medium, dis-fast@0.5, ...)")
      ->capture_default_str();
  sub->add_option("--frames", o.frames, "Frames of each video")->check(CLI::Range(3, 100000))->capture_default_str();
  sub->add_option("--work", o.work, "Keep the simulated video here (default: a temporary folder, removed)");
  sub->callback([] { run(o); });
});

}  // namespace
}  // namespace cmd_bench_extract
}  // namespace fvl::cli

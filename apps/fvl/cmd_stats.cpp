// fvl stats: dataset statistics like the paper's Fig. 3 for a track store or a KITTI folder, and
// with --box-noise the noise of its tracks' boxes against reference boxes (what --jitter imitates).
#include <cstdio>
#include <filesystem>
#include <memory>

#include <nlohmann/json.hpp>

#include "command.hpp"
#include "options.hpp"
#include "fvl/core/version.hpp"
#include "fvl/data/box_noise.hpp"
#include "fvl/data/dataset.hpp"
#include "fvl/data/dataset_stats.hpp"

namespace cmd_stats {
namespace {

struct Options {
  fvl::cli::DataOptions data;
  std::string out, box_noise;
  int past = 10, future = 10;
};

fvl::cli::RegisterCommand reg(25, [](CLI::App& app) {
  auto o = std::make_shared<Options>();
  auto* cmd = app.add_subcommand("stats", "Dataset statistics (track lengths, ego yaw, trajectory lengths) as text and pictures");
  fvl::cli::add_data_options(cmd, o->data);
  cmd->add_option("--out", o->out, "Folder for the pictures and stats.json")->required();
  fvl::cli::add_horizon_options(cmd, o->past, o->future);
  cmd->add_option("--box-noise", o->box_noise,
                  "KITTI: also measure how the boxes of the tracks (--tracks) differ from the reference boxes of this "
                  "folder (e.g. DATA/label_02), read with the same --classes and --sequences: bias, spread, "
                  "frame-to-frame jitter and its tails, and the fvl train --jitter options that imitate it; "
                  "box_noise.json in --out (docs/METHODS.md, Box jitter)");
  cmd->callback([o] {
    const fvl::TrackSet set = fvl::cli::load_data(o->data, o->data.dataset());
    if (!o->box_noise.empty()) {
      fvl::cli::DataOptions reference = o->data;
      reference.tracks = {o->box_noise};
      const fvl::BoxNoise noise =
          fvl::measure_box_noise(set, fvl::cli::load_data(reference, reference.dataset()), o->box_noise);
      std::fputs(noise.format_text().c_str(), stdout);
      std::filesystem::create_directories(o->out);
      fvl::write_result_json(std::filesystem::path(o->out) / "box_noise.json", noise.to_json());
    }
    fvl::WindowSpec spec;
    spec.past = o->past;
    spec.future = o->future;
    const fvl::DatasetStats stats = fvl::compute_dataset_stats(set, spec);
    std::fputs(stats.format_text().c_str(), stdout);
    stats.save(o->out);
    std::printf("wrote %s/{track_lengths,ego_yaw,trajectory_train,trajectory_test}.{png,svg} and stats.json\n",
                o->out.c_str());
  });
});

}  // namespace
}  // namespace cmd_stats

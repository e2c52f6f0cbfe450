// fvl stats: dataset statistics like the paper's Fig. 3 for a track store or a KITTI folder.
#include <cstdio>
#include <memory>

#include "command.hpp"
#include "options.hpp"
#include "fvl/data/dataset.hpp"
#include "fvl/data/dataset_stats.hpp"

namespace cmd_stats {
namespace {

struct Options {
  fvl::cli::DataOptions data;
  std::string out;
  int past = 10, future = 10;
};

fvl::cli::RegisterCommand reg(25, [](CLI::App& app) {
  auto o = std::make_shared<Options>();
  auto* cmd = app.add_subcommand("stats", "Dataset statistics (track lengths, ego yaw, trajectory lengths) as text and pictures");
  fvl::cli::add_data_options(cmd, o->data);
  cmd->add_option("--out", o->out, "Folder for the pictures and stats.json")->required();
  fvl::cli::add_horizon_options(cmd, o->past, o->future);
  cmd->callback([o] {
    const fvl::TrackSet set = fvl::cli::load_data(o->data, o->data.dataset());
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

// fvl store merge: folds the metadata files of a sharded store into store.json (data/store.hpp).
#include <memory>

#include <fmt/format.h>

#include "command.hpp"
#include "fvl/data/store.hpp"

namespace cmd_store {
namespace {

fvl::cli::RegisterCommand reg(26, [](CLI::App& app) {
  auto dir = std::make_shared<std::string>();
  auto* store = app.add_subcommand("store", "Track store maintenance");
  store->require_subcommand(1);
  auto* merge = store->add_subcommand(
      "merge",
      "Fold the shards' metadata files (store.shard-I-of-N.json, written by fvl extract/simulate --shard) into "
      "store.json, after reading every track. Readers see the same store before and after; run it once no shard "
      "is writing");
  merge->add_option("dir", *dir, "Track store folder")->required();
  merge->callback([dir] {
    const fvl::StoreMerge m = fvl::merge_track_store(*dir);
    if (m.merged_files.empty())
      fmt::print("{}: no shard files, store.json lists {} videos; nothing to merge\n", *dir, m.videos);
    else
      fmt::print("{}: merged {} shard files into store.json ({} videos)\n", *dir, m.merged_files.size(), m.videos);
  });
});

}  // namespace
}  // namespace cmd_store

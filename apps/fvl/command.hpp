#pragma once
// Subcommands register themselves here, one file each, so the command line grows without a
// central list to edit. `order` sorts them in `fvl --help`.

#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace fvl::cli {

using CommandSetup = std::function<void(CLI::App& app)>;

struct Registered {
  int order;
  CommandSetup setup;
};
std::vector<Registered>& registry();

/// A command file registers itself from `namespace cmd_<file> { namespace { ... } }`: the
/// commands compile in unity batches (apps/CMakeLists.txt), where two files' anonymous namespaces
/// would be one.
struct RegisterCommand {
  RegisterCommand(int order, CommandSetup setup) { registry().push_back({order, std::move(setup)}); }
};

/// `fvl bench`, for files that add a benchmark beside cmd_bench.cpp's (register with an order
/// after its 90): the existing subcommand, or a new one when it has not registered.
inline CLI::App* bench_command(CLI::App& app) {
  try {
    return app.get_subcommand("bench");
  } catch (const CLI::OptionNotFound&) {
    CLI::App* bench = app.add_subcommand("bench", "Speed benchmarks");
    bench->require_subcommand(1);
    return bench;
  }
}

/// Options every subcommand shares, parsed before the subcommand runs.
struct GlobalOptions {
  int threads = 0;     ///< 0 = all cores
  bool quiet = false;  ///< no progress bars
  std::string data_dir;  ///< --data-dir (core/paths.hpp's data_dir)
};
GlobalOptions& global_options();

}  // namespace fvl::cli

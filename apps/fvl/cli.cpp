// The fvl command line: the global options, the subcommands' registry, the exit statuses.
#include "cli.hpp"

#include <algorithm>
#include <cstdio>
#include <exception>
#include <string>

#include "command.hpp"
#include "terminal_progress.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/core/threads.hpp"
#include "fvl/core/version.hpp"
#include "fvl/kernels/gemm.hpp"
#include "wording.hpp"

namespace fvl::cli {
std::vector<Registered>& registry() {
  static std::vector<Registered> r;
  return r;
}
GlobalOptions& global_options() {
  static GlobalOptions g;
  return g;
}

int run(int argc, char** argv) {
  CLI::App app{"fvl: predicts the future bounding boxes of the vehicles seen by a car's forward camera\n"
               "(Yao et al., \"Egocentric Vision-based Future Vehicle Localization\", ICRA 2019)."};
  app.require_subcommand(1);
  auto& g = global_options();
  app.add_option("--threads", g.threads, "Compute threads (0 = all cores)")->check(CLI::NonNegativeNumber);
  app.add_flag("--quiet", g.quiet, "No progress bars");
  app.add_option("--data-dir", g.data_dir,
                 "The data folder (KITTI parts laid out as docs/DATA.md says) for the commands that look for data "
                 "themselves (fvl bench); default: the environment variable FVL_DATA_DIR");
  app.set_version_flag("--version", fvl::version_line(), "The version and the git commit fvl was built from");
  app.parse_complete_callback([&g] {
    fvl::set_progress_sink(g.quiet ? nullptr : terminal_progress());
    fvl::configure_threads(g.threads);
    // Every command: a training step's tensors freed and allocated again would otherwise be
    // page-faulted in anew at each step (fvl train: 10% of its time at the paper's shapes).
    fvl::kernels::keep_freed_memory();
    if (!g.data_dir.empty()) fvl::set_data_dir(g.data_dir);
  });
  auto& commands = registry();
  std::stable_sort(commands.begin(), commands.end(),
                   [](const Registered& a, const Registered& b) { return a.order < b.order; });
  for (auto& c : commands) c.setup(app);
  // An unknown command gets its own name back, not CLI11's "A subcommand is required".
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--threads" || a == "--data-dir") ++i;
    if (a.starts_with("-")) continue;
    bool known = false;
    for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) known = known || sub->check_name(a);
    if (!known) {
      std::fprintf(stderr, "fvl: error: '%s' is not an fvl command (fvl --help lists them)\n", a.c_str());
      return 2;
    }
    break;
  }
  fvl::install_stop_handlers();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // A wrong option is bad input like a wrong file: status 2 (--help stays 0).
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const fvl::Stopped& e) {
    std::fprintf(stderr, "fvl: stopped by %s: %s\n", fvl::signal_name(e.signal()).c_str(), cli_wording(e.what()).c_str());
    return 128 + e.signal();  // the shell's status for a process a signal ended
  } catch (const fvl::InputError& e) {
    std::fprintf(stderr, "fvl: error: %s\n", cli_wording(e.what()).c_str());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fvl: error: %s\n", cli_wording(e.what()).c_str());
    return 1;
  }
  return 0;
}

}  // namespace fvl::cli

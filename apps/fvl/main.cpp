// fvl: future vehicle localization in egocentric video (Yao et al., ICRA 2019), in C++.
#include <algorithm>
#include <cstdio>
#include <exception>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/threads.hpp"

namespace fvl::cli {
std::vector<Registered>& registry() {
  static std::vector<Registered> r;
  return r;
}
GlobalOptions& global_options() {
  static GlobalOptions g;
  return g;
}
}  // namespace fvl::cli

int main(int argc, char** argv) {
  using namespace fvl::cli;
  CLI::App app{"fvl: predicts the future bounding boxes of the vehicles seen by a car's forward camera\n"
               "(Yao et al., \"Egocentric Vision-based Future Vehicle Localization\", ICRA 2019)."};
  app.require_subcommand(1);
  auto& g = global_options();
  app.add_option("--threads", g.threads, "Compute threads (0 = all cores)")->check(CLI::NonNegativeNumber);
  app.add_flag("--quiet", g.quiet, "No progress bars");
  app.parse_complete_callback([&g] {
    fvl::ProgressBar::set_enabled(!g.quiet);
    fvl::configure_threads(g.threads);
  });
  auto& commands = registry();
  std::stable_sort(commands.begin(), commands.end(),
                   [](const Registered& a, const Registered& b) { return a.order < b.order; });
  for (auto& c : commands) c.setup(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const fvl::InputError& e) {
    std::fprintf(stderr, "fvl: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fvl: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

// `fvl eval`: the paper's Table II on a dataset's test windows.
#include <cstdio>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/eval/evaluate.hpp"
#include "fvl/eval/plots.hpp"
#include "fvl/models/baselines.hpp"
#include "options.hpp"

namespace fvl::cli {
namespace {

struct EvalOptions {
  DataOptions data;
  WindowSpec spec;
  std::string models = "linear,constaccel";
  std::string split = "test";
  std::string json_path = "fvl-eval.json";
  std::string plots_dir;
};

std::unique_ptr<Predictor> make_predictor(const std::string& name) {
  if (name == "linear") return std::make_unique<LinearBaseline>();
  if (name == "constaccel") return std::make_unique<ConstAccelBaseline>();
  throw InputError("--models", "unknown model '" + name + "' (known: linear, constaccel)");
}

void run(const EvalOptions& o) {
  const TrackSet all = load_dataset(o.data.path, o.data.dataset());
  const TrackSet set = select_split(all, parse_split_selection(o.split));
  std::vector<std::unique_ptr<Predictor>> owned;
  std::vector<Predictor*> models;
  for (const auto& name : split_list(o.models)) {
    owned.push_back(make_predictor(name));
    models.push_back(owned.back().get());
  }
  if (models.empty()) throw InputError("--models", "no model given");
  const auto windows = make_windows(set.tracks, o.spec);
  const WindowBatch batch = make_batch(set.tracks, windows, o.spec);
  const std::string label = fmt::format("{} [{} split, {} videos, {} tracks]", o.data.path, o.split, set.videos.size(), set.tracks.size());
  const EvaluationTable table = evaluate(models, batch, o.spec, label);
  std::fputs(table.format_text().c_str(), stdout);
  if (!o.json_path.empty()) {
    write_file_atomic(o.json_path, table.to_json().dump(2) + "\n");
    std::printf("\nwrote %s\n", o.json_path.c_str());
  }
  if (!o.plots_dir.empty()) {
    const auto files = write_evaluation_plots(table, o.plots_dir, set.videos.empty() ? 10.0 : set.videos.front().fps);
    std::printf("wrote %zu pictures to %s (error against horizon per model, Table II as table.png; PNG and SVG)\n", files.size(),
                o.plots_dir.c_str());
  }
}

RegisterCommand reg(40, [](CLI::App& app) {
  auto opts = std::make_shared<EvalOptions>();
  auto* cmd = app.add_subcommand("eval", "Evaluate models on a dataset's test windows: the paper's Table II (FDE / ADE / FIOU, easy / challenging / all)");
  add_data_options(cmd, opts->data);
  add_window_options(cmd, opts->spec);
  cmd->add_option("--models", opts->models, "Comma-separated models: linear, constaccel")->capture_default_str();
  cmd->add_option("--split", opts->split, "Which videos to evaluate: test, train or all")
      ->check(CLI::IsMember({"test", "train", "all"}))->capture_default_str();
  cmd->add_option("--json", opts->json_path, "Write the table as JSON here (empty: don't)")->capture_default_str();
  cmd->add_option("--plots", opts->plots_dir,
                  "Write pictures here: error against horizon per model (all, easy, challenging), IoU against "
                  "horizon, and Table II as table.png, each PNG and SVG");
  cmd->callback([opts] { run(*opts); });
});

}  // namespace
}  // namespace fvl::cli

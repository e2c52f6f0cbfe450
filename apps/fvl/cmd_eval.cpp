// `fvl eval`: the paper's Table II on a dataset's test windows.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/eval/evaluate.hpp"
#include "fvl/eval/plots.hpp"
#include "fvl/models/baselines.hpp"
#include "fvl/train/checkpoint.hpp"
#include "fvl/train/checkpoint_file.hpp"
#include "options.hpp"

namespace fvl::cli {
namespace {

struct EvalOptions {
  DataOptions data;
  WindowSpec spec;
  std::string models = "linear,constaccel";
  std::string split = "test";
  std::string json_path = "fvl-eval.json";
  std::string checkpoints;              ///< --checkpoints DIR: run folders DIR/<model>/
  std::vector<std::string> checkpoint;  ///< --checkpoint NAME=PATH
  int hidden = 0;                       ///< expected hidden size of the learned models; 0 = any
  std::string plots_dir;
};

namespace fs = std::filesystem;

// The learned models are the names `fvl train --model` takes; a run folder is named after its model.
const std::vector<std::string> kLearned = {"x", "xe", "xo", "xoe", "conv1d"};

bool is_learned(const std::string& name) { return std::count(kLearned.begin(), kLearned.end(), name) > 0; }

// "x (RNN-ED-X hidden 512), xoe (no best.pt)": what a --checkpoints folder offers.
std::string describe_runs(const fs::path& dir) {
  std::vector<std::string> items;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (!entry.is_directory()) continue;
    const fs::path best = best_checkpoint(entry.path());
    std::string what;
    if (!fs::exists(best)) {
      what = "no best.pt";
    } else {
      try {
        what = describe_model(checkpoint_model(read_checkpoint_header(best), best));
      } catch (const InputError&) {
        what = "unreadable best.pt";
      }
    }
    items.push_back(entry.path().filename().string() + " (" + what + ")");
  }
  std::sort(items.begin(), items.end());
  if (items.empty()) return "no run folders";
  return fmt::format("{}", fmt::join(items, ", "));
}

// NAME=PATH pairs of --checkpoint.
std::map<std::string, fs::path> explicit_checkpoints(const std::vector<std::string>& given,
                                                     const std::vector<std::string>& models) {
  std::map<std::string, fs::path> out;
  for (const auto& item : given) {
    const auto eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == item.size())
      throw InputError("--checkpoint", "'" + item + "' is not NAME=PATH (e.g. xoe=runs/kitti-xoe)");
    const std::string name = item.substr(0, eq);
    if (!is_learned(name))
      throw InputError("--checkpoint", "'" + name + "' is not a learned model (x, xe, xo, xoe, conv1d)");
    if (std::count(models.begin(), models.end(), name) == 0)
      throw InputError("--checkpoint", "'" + name + "' is not in --models");
    if (!out.emplace(name, item.substr(eq + 1)).second)
      throw InputError("--checkpoint", "'" + name + "' given twice");
  }
  return out;
}

// A learned row: its run folder (or checkpoint file), checked against what the evaluation asks.
std::unique_ptr<Predictor> load_learned(const std::string& name, const EvalOptions& o,
                                        const std::map<std::string, fs::path>& named) {
  fs::path where;
  if (const auto it = named.find(name); it != named.end()) {
    where = it->second;
  } else if (!o.checkpoints.empty()) {
    const fs::path dir = o.checkpoints;
    if (!fs::is_directory(dir)) throw InputError(dir.string(), "no such folder (--checkpoints)");
    where = dir / name;
    if (!fs::exists(best_checkpoint(where)))
      throw InputError(dir.string(), fmt::format("no checkpoint for --models {}: expected the run folder {} "
                                                 "(fvl train --model {} --out {}); the folder holds: {}",
                                                 name, best_checkpoint(where).string(), name, where.string(),
                                                 describe_runs(dir)));
  } else {
    throw InputError("--models", fmt::format("{} is a learned model: give --checkpoints DIR (run folder DIR/{}) or "
                                             "--checkpoint {}=PATH",
                                             name, name, name));
  }
  std::unique_ptr<Predictor> predictor = load_predictor(where, name);  // another model: an error naming the file
  const fs::path file = fs::is_directory(where) ? best_checkpoint(where) : where;
  const ModelConfig found = checkpoint_model(read_checkpoint_header(file), file);
  if (found.past != o.spec.past || found.future != o.spec.future)
    throw InputError(file.string(), fmt::format("checkpoint was trained on windows of past {} future {}, but the "
                                                "evaluation uses past {} future {} (--past, --future)",
                                                found.past, found.future, o.spec.past, o.spec.future));
  if (o.hidden > 0 && found.hidden != o.hidden)
    throw InputError(file.string(), fmt::format("checkpoint is {}, but --hidden {} was asked", describe_model(found),
                                                o.hidden));
  return predictor;
}

std::unique_ptr<Predictor> make_predictor(const std::string& name, const EvalOptions& o,
                                          const std::map<std::string, fs::path>& named) {
  if (name == "linear") return std::make_unique<LinearBaseline>();
  if (name == "constaccel") return std::make_unique<ConstAccelBaseline>();
  if (is_learned(name)) return load_learned(name, o, named);
  throw InputError("--models", "unknown model '" + name + "' (known: linear, constaccel, x, xe, xo, xoe, conv1d)");
}

void run(const EvalOptions& o) {
  std::vector<std::unique_ptr<Predictor>> owned;
  std::vector<Predictor*> models;
  const std::vector<std::string> names = split_list(o.models);
  const auto named = explicit_checkpoints(o.checkpoint, names);
  for (const auto& name : names) {
    owned.push_back(make_predictor(name, o, named));
    models.push_back(owned.back().get());
  }
  if (models.empty()) throw InputError("--models", "no model given");
  // The models first: a missing checkpoint is reported before a large dataset is read.
  DatasetOptions dataset = o.data.dataset();
  for (Predictor* m : models) dataset.needs_flow = dataset.needs_flow || m->uses_flow();
  const TrackSet all = load_dataset(o.data.path, dataset);
  const TrackSet set = select_split(all, parse_split_selection(o.split));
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
  cmd->add_option("--models", opts->models,
                  "Comma-separated models: linear, constaccel (baselines); x, xe, xo, xoe, conv1d (learned: need "
                  "--checkpoints or --checkpoint)")
      ->capture_default_str();
  cmd->add_option("--checkpoints", opts->checkpoints,
                  "Folder of training runs, one per learned model, named as fvl train --model names it: DIR/x/best.pt "
                  "is RNN-ED-X, DIR/xoe/best.pt RNN-ED-XOE, DIR/conv1d/best.pt Conv1D (fvl train --model x --out DIR/x)");
  cmd->add_option("--checkpoint", opts->checkpoint,
                  "NAME=PATH: the run folder or checkpoint file of one learned model (overrides --checkpoints; "
                  "repeatable)");
  cmd->add_option("--hidden", opts->hidden, "Check that the learned models have this hidden size (0: any)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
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

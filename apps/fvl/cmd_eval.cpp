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
#include "fvl/data/ego_windows.hpp"
#include "fvl/eval/ego_eval.hpp"
#include "fvl/eval/evaluate.hpp"
#include "fvl/kernels/gemm.hpp"
#include "fvl/models/precision.hpp"
#include "fvl/models/ego_source.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/eval/plots.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/version.hpp"
#include "fvl/models/registry.hpp"
#include "fvl/online/drift.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "options.hpp"

namespace fvl::cli {
namespace cmd_eval {
namespace {

struct EvalOptions {
  DataOptions data;
  WindowSpec spec;
  std::string models = "linear,constaccel";
  std::string split = "test";
  std::string point = "centre";
  std::string json_path;
  std::vector<std::string> checkpoints;  ///< --checkpoints DIR[,DIR...]: run folders DIR/<model>/, one set per seed
  std::vector<std::string> checkpoint;   ///< --checkpoint NAME=PATH, repeatable (several runs of one model)
  std::vector<std::string> compare;      ///< --compare NAME: paired bootstrap of every other row against it
  bool online_drift = false;
  int hidden = 0;                       ///< expected hidden size of the learned models; 0 = any
  std::string plots_dir;
  std::vector<std::string> ego = {"planned"};  ///< --ego: the sources of E for the -E models, one row each
  std::vector<std::string> ego_models;         ///< --ego-model: runs of the ego-motion predictor
  int samples = -1;                            ///< --samples K; -1: 20 when a model is stochastic, else none
  int kde_samples = 2000;
  std::int64_t kde_windows = 10000;
  std::uint64_t sample_seed = 1;
  std::string precision = "fp32";
  bool precision_diff = false;  ///< also the bf16-against-fp32 difference of every learned run
};

namespace fs = std::filesystem;

// The learned models are the names `fvl train --model` takes; a run folder is named after its model.
bool is_learned(const std::string& name) {
  const auto m = find_model(name);
  return m && m->family->role() == ModelRole::Learned && m->cli() == name;
}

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
std::map<std::string, std::vector<fs::path>> explicit_checkpoints(const std::vector<std::string>& given,
                                                                  const std::vector<std::string>& models) {
  std::map<std::string, std::vector<fs::path>> out;
  for (const auto& item : given) {
    const auto eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == item.size())
      throw InputError("--checkpoint", "'" + item + "' is not NAME=PATH (e.g. xoe=runs/kitti-xoe)");
    const std::string name = item.substr(0, eq);
    if (!is_learned(name))
      throw InputError("--checkpoint", "'" + name + "' is not a learned model (" + model_name_list({ModelRole::Learned}, ", ") + ")");
    if (std::count(models.begin(), models.end(), name) == 0)
      throw InputError("--checkpoint", "'" + name + "' is not in --models");
    out[name].push_back(item.substr(eq + 1));  // several: runs of one model (seeds), one row
  }
  return out;
}

// One run of a learned model from its run folder (or checkpoint file), checked against what the
// evaluation asks.
std::shared_ptr<Predictor> load_run(const std::string& name, const fs::path& where, const EvalOptions& o) {
  std::shared_ptr<Predictor> predictor = load_predictor(where, name);  // another model: an error naming the file
  predictor->set_precision(precision_option(o.precision));
  const fs::path file = fs::is_directory(where) ? best_checkpoint(where) : where;
  const ModelConfig found = checkpoint_model(read_checkpoint_header(file), file);
  check_horizon(found, o.spec, file.string(), "checkpoint", "the evaluation (--past, --future)");
  if (o.hidden > 0 && found.hidden != o.hidden)
    throw InputError(file.string(), fmt::format("checkpoint is {}, but --hidden {} was asked", describe_model(found),
                                                o.hidden));
  return predictor;
}

// A learned row: one run per --checkpoints folder (or per --checkpoint NAME=PATH).
std::vector<std::shared_ptr<Predictor>> load_learned(const std::string& name, const EvalOptions& o,
                                                     const std::map<std::string, std::vector<fs::path>>& named) {
  std::vector<fs::path> where;
  if (const auto it = named.find(name); it != named.end()) {
    where = it->second;
  } else if (!o.checkpoints.empty()) {
    for (const fs::path dir : o.checkpoints) {
      if (!fs::is_directory(dir)) throw InputError(dir.string(), "no such folder (--checkpoints)");
      if (!fs::exists(best_checkpoint(dir / name)))
        throw InputError(dir.string(), fmt::format("no checkpoint for --models {}: expected the run folder {} "
                                                   "(fvl train --model {} --out {}); the folder holds: {}",
                                                   name, best_checkpoint(dir / name).string(), name,
                                                   (dir / name).string(), describe_runs(dir)));
      where.push_back(dir / name);
    }
  } else {
    throw InputError("--models", fmt::format("{} is a learned model: give --checkpoints DIR (run folder DIR/{}) or "
                                             "--checkpoint {}=PATH",
                                             name, name, name));
  }
  std::vector<std::shared_ptr<Predictor>> runs;
  for (const fs::path& w : where) runs.push_back(load_run(name, w, o));
  return runs;
}

std::vector<std::shared_ptr<Predictor>> make_predictors(const std::string& name, const EvalOptions& o,
                                                        const std::map<std::string, std::vector<fs::path>>& named) {
  if (const auto m = find_model(name); m && m->cli() == name && m->family->role() == ModelRole::Baseline)
    return {m->family->make_baseline(m->member)};
  if (is_learned(name)) return load_learned(name, o, named);
  throw InputError("--models", "unknown model '" + name + "' (known: " +
                                   model_name_list({ModelRole::Baseline, ModelRole::Learned}, ", ") + ")");
}

void run(const EvalOptions& o) {
  const kernels::Precision precision = precision_option(o.precision);  // a bad value before anything is read
  const std::vector<std::string> names = split_list(o.models);
  if (names.empty()) throw InputError("--models", "no model given");
  for (const auto& c : o.compare)
    if (std::count(names.begin(), names.end(), c) == 0)
      throw InputError("--compare", "'" + c + "' is not in --models");
  const auto named = explicit_checkpoints(o.checkpoint, names);
  std::vector<EgoSource> sources;
  for (const auto& e : o.ego) {
    const EgoSource src = parse_ego_source(e, "--ego");
    if (std::count(sources.begin(), sources.end(), src) == 0) sources.push_back(src);
  }
  if (sources.empty()) throw InputError("--ego", "no ego-motion source given (planned, predicted, none)");
  // The ego-motion predictors feed the -E models' predicted E: run i of a row with as many runs as
  // there are predictors uses predictor i (seed with seed), any other row the first; all of them
  // are the runs of the ego table's row.
  std::vector<std::shared_ptr<EgoPredictor>> egos;
  for (const auto& f : o.ego_models) egos.push_back(load_ego_predictor(f));
  const bool predicted = std::count(sources.begin(), sources.end(), EgoSource::Predicted) > 0;
  if (predicted && egos.empty())
    throw InputError("--ego predicted", "needs --ego-model FILE (an ego-motion predictor: fvl train --model ego)");
  const std::shared_ptr<EgoPredictor> ego = egos.empty() ? nullptr : egos.front();
  for (const auto& e : egos)
    if (e->past() > 0) check_horizon({e->past(), e->future()}, o.spec, "--ego-model", e->describe(), "the evaluation");
  // The models first: a missing checkpoint is reported before a large dataset is read.
  std::vector<std::vector<std::shared_ptr<Predictor>>> loaded;
  bool needs_flow = false;
  for (const auto& name : names) {
    loaded.push_back(make_predictors(name, o, named));
    for (const auto& p : loaded.back()) needs_flow = needs_flow || p->uses_flow();
  }
  DatasetOptions dataset = o.data.dataset();
  dataset.needs_flow = needs_flow;
  const TrackSet all = load_data(o.data, dataset);
  const TrackSet set = select_split(all, parse_split_selection(o.split));
  const auto windows = make_windows(set.tracks, o.spec);
  const WindowBatch batch = make_batch(set.tracks, windows, o.spec);
  const std::string label = fmt::format("{} [{} split, {} videos, {} tracks]", o.data.path, o.split, set.videos.size(), set.tracks.size());
  // One row per model, and per source of E for the models that read it (--ego).
  std::vector<ModelRuns> rows;
  std::vector<std::string> row_names;  // the --models name of each row
  std::vector<EgoSource> row_sources;
  std::vector<std::shared_ptr<Predictor>> wrapped;  // keeps the sourced predictors alive
  for (std::size_t i = 0; i < names.size(); ++i) {
    const bool reads_e = !loaded[i].empty() && loaded[i].front()->uses_planned_ego();
    for (EgoSource src : reads_e ? sources : std::vector<EgoSource>{EgoSource::Planned}) {
      ModelRuns r;
      for (std::size_t k = 0; k < loaded[i].size(); ++k) {
        const auto& p = loaded[i][k];
        wrapped.push_back(with_ego_source(p, src, egos.size() == loaded[i].size() ? egos[k] : ego));
        r.runs.push_back(wrapped.back().get());
      }
      rows.push_back(std::move(r));
      row_names.push_back(names[i]);
      row_sources.push_back(src);
    }
  }
  bool stochastic = false;
  for (const auto& runs : loaded)
    for (const auto& p : runs) stochastic = stochastic || p->stochastic();
  SampleOptions sampling;
  sampling.best_of = o.samples >= 0 ? o.samples : (stochastic ? 20 : 0);
  sampling.kde_samples = o.kde_samples;
  sampling.kde_windows = o.kde_windows;
  sampling.seed = o.sample_seed;
  EvaluationTable table =
      evaluate(rows, batch, o.spec, label, parse_metric_point(o.point, "--point"), 4096, sampling);
  if (!o.compare.empty()) {
    std::vector<int> group;  // the track each window was cut from
    for (const Window& w : windows) group.push_back(w.track);
    std::vector<bool> hard(table.easy.size());
    for (std::size_t i = 0; i < hard.size(); ++i) hard[i] = !table.easy[i];
    for (const auto& reference : o.compare) {
      // The reference's first row (its planned-E row, or its only one).
      const std::size_t ref =
          static_cast<std::size_t>(std::find(row_names.begin(), row_names.end(), reference) - row_names.begin());
      for (std::size_t i = 0; i < rows.size(); ++i) {
        if (i == ref) continue;
        for (const auto& [which, mask] : {std::pair{"all", std::vector<bool>{}}, std::pair{"easy", table.easy},
                                          std::pair{"challenging", hard}}) {
          FdeComparison c = compare_fde(table.rows[i], table.rows[ref], group, mask);
          c.which = which;
          table.comparisons.push_back(c);
        }
      }
    }
  }
  std::fputs(table.format_text().c_str(), stdout);
  nlohmann::json j = table.to_json();
  if (precision != kernels::Precision::Fp32) {  // fp32: the JSON as before
    std::printf("\nlearned models' matrix products: %s\n", precision_summary(precision).c_str());
    j["precision"] = kernels::to_string(precision);
    j["precision_ran"] = kernels::to_string(kernels::effective(precision));
  }
  if (o.precision_diff) {
    std::printf("\nbf16 against fp32 inference of the same checkpoints, %lld windows%s: box difference px (largest "
                "coordinate, mean, largest centre shift), All FDE / ADE fp32 -> bf16\n",
                static_cast<long long>(batch.size()),
                kernels::effective(kernels::Precision::Bf16) == kernels::Precision::Bf16
                    ? ""
                    : " (no AVX512-BF16 here: both runs are fp32)");
    nlohmann::json diffs = nlohmann::json::array();
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (!is_learned(names[i])) continue;
      for (const auto& p : loaded[i]) {
        const PrecisionDifference d = precision_difference(*p, batch, o.spec.future, precision);
        std::printf("  %-12s largest %.3f  mean %.4f  centre %.3f   FDE %.3f -> %.3f  ADE %.3f -> %.3f\n",
                    d.model.c_str(), d.max_px, d.mean_px, d.max_centre_px, d.fde_fp32, d.fde_bf16, d.ade_fp32,
                    d.ade_bf16);
        diffs.push_back(d.to_json());
      }
    }
    j["precision_difference"] = diffs;
  }
  if (sources.size() > 1 || sources.front() != EgoSource::Planned) {
    std::printf("\nfuture ego-motion E of the -E rows: %s",
                fmt::format("{}", fmt::join(o.ego, ", ")).c_str());
    if (ego)
      std::printf(" (pred-E: %s, %s%s)", ego->describe().c_str(),
                  fmt::format("{}", fmt::join(o.ego_models, ", ")).c_str(),
                  egos.size() > 1 ? "; run i of a row of as many runs uses the i-th" : "");
    std::printf("; no-E: zeros\n");
    j["ego_sources"] = o.ego;
  }
  if (!egos.empty()) {
    // The ego-motion predictor against its baselines, on every video time step of the split.
    const EgoWindows samples = make_ego_windows(set, o.spec);
    std::vector<EgoRuns> ego_table_rows(1);
    for (const auto& e : egos) ego_table_rows[0].runs.push_back(e.get());
    ConstantVelocityEgo constant_velocity;
    ZeroEgo zero;
    if (ego->name() != constant_velocity.name()) ego_table_rows.push_back({"", {&constant_velocity}});
    ego_table_rows.push_back({"", {&zero}});
    const EgoEvalTable et = evaluate_ego(ego_table_rows, samples, fmt::format("{} [{} split]", o.data.path, o.split));
    std::printf("\n%s", et.format_text().c_str());
    j["ego_motion"] = et.to_json();
  }
  if (o.online_drift) {
    // Streaming against Window (the paper's model) on the same videos, per RNN-ED run.
    std::printf("\nOnline history modes on the %s split: Streaming (one encoder state per track) against Window (the "
                "offline tau-frame window), FDE / ADE px\n",
                o.split.c_str());
    nlohmann::json drift = nlohmann::json::array();
    for (std::size_t i = 0; i < names.size(); ++i) {
      for (const auto& p : loaded[i]) {
        if (!p->streaming_model()) continue;  // no history mode
        Progress bar("online drift " + p->name(), static_cast<std::int64_t>(0), "frames");
        const OnlineDrift d = measure_online_drift(p, set, &bar);
        bar.finish();
        std::printf("  %-12s %7lld predictions  window %6.2f / %6.2f  streaming %6.2f / %6.2f  difference %+6.2f / %+6.2f"
                    "  final gap mean %.2f max %.2f\n",
                    d.model.c_str(), static_cast<long long>(d.predictions), d.window_fde, d.window_ade,
                    d.streaming_fde, d.streaming_ade, d.streaming_fde - d.window_fde, d.streaming_ade - d.window_ade,
                    d.gap_final_mean, d.gap_final_max);
        drift.push_back(d.to_json());
      }
    }
    j["online_drift"] = drift;
  }
  if (!o.json_path.empty()) {
    write_result_json(o.json_path, j);
    std::printf("\nwrote %s\n", o.json_path.c_str());
  }
  const double fps = set.videos.empty() ? 10.0 : set.videos.front().fps;
  if (!o.plots_dir.empty()) {
    const auto files = write_evaluation_plots(table, o.plots_dir, fps);
    std::printf("wrote %zu pictures to %s (error against horizon per model, Table II as table.png%s; PNG and SVG)\n",
                files.size(), o.plots_dir.c_str(), table.has_densities() ? ", the reliability diagram as reliability.png" : "");
  } else if (!o.json_path.empty() && table.has_densities()) {
    // The reliability diagram beside the JSON when there is no --plots folder.
    const fs::path json_path = o.json_path;
    const fs::path png = json_path.parent_path() / (json_path.stem().string() + "_reliability.png");
    reliability_figure(table, fps).save(png);
    std::printf("wrote %s (the reliability diagram)\n", png.string().c_str());
  }
}

RegisterCommand reg(40, [](CLI::App& app) {
  auto opts = std::make_shared<EvalOptions>();
  auto* cmd = app.add_subcommand("eval", "Evaluate models on a dataset's test windows: the paper's Table II (FDE / ADE / FIOU, easy / challenging / all)");
  add_data_options(cmd, opts->data);
  add_window_options(cmd, opts->spec);
  cmd->add_option("--models", opts->models,
                  "Comma-separated models: " + model_name_list({ModelRole::Baseline}, ", ") + " (baselines); " +
                      model_name_list({ModelRole::Learned}, ", ") + " (learned: need --checkpoints or --checkpoint)")
      ->capture_default_str();
  cmd->add_option("--checkpoints", opts->checkpoints,
                  "Folder of training runs, one per learned model, named as fvl train --model names it: DIR/x/best.pt "
                  "is RNN-ED-X, DIR/xoe/best.pt RNN-ED-XOE, DIR/conv1d/best.pt Conv1D (fvl train --model x --out DIR/x). "
                  "Several folders (comma-separated or repeated), e.g. one per training seed: each learned row is "
                  "then the mean ± std over them")
      ->delimiter(',');
  cmd->add_option("--checkpoint", opts->checkpoint,
                  "NAME=PATH: the run folder or checkpoint file of one learned model (overrides --checkpoints; "
                  "repeatable; several for one NAME are runs of one row)");
  cmd->add_option("--compare", opts->compare,
                  "Model(s) of --models to compare every other row against: the FDE difference with a 95% interval of a "
                  "paired bootstrap over test tracks and training runs, on all, easy and challenging cases")
      ->delimiter(',');
  cmd->add_option("--ego", opts->ego,
                  "Future ego-motion E of the -E models (RNN-ED-XE, -XOE), comma-separated, one row each: planned (the "
                  "recorded future poses, the paper's), predicted (the ego-motion predictor of --ego-model from the past "
                  "poses: row 'pred-E'), none (zeros: 'no-E')")
      ->delimiter(',');
  cmd->add_option("--ego-model", opts->ego_models,
                  "Ego-motion predictor(s) (fvl train --model ego: checkpoint or run folder; or constvel): the table of its error "
                  "against constant velocity and zero motion (several: runs, mean ± std); the first feeds --ego predicted")
      ->delimiter(',');
  add_precision_option(cmd, opts->precision);
  cmd->add_flag("--precision-diff", opts->precision_diff,
                "Also predict every test window with each learned run in fp32 and in bf16 and print how far the "
                "boxes move (largest and mean difference, px) and the All FDE / ADE of both");
  cmd->add_flag("--online-drift", opts->online_drift,
                "Also replay the test videos through the online predictor and print how far the Streaming history "
                "mode drifts from the Window mode (the paper's model) for each run of RNN-ED or the CVAE (their best guess)");
  cmd->add_option("--hidden", opts->hidden, "Check that the learned models have this hidden size (0: any)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--split", opts->split, "Which videos to evaluate: test, train or all")
      ->check(CLI::IsMember({"test", "train", "all"}))->capture_default_str();
  cmd->add_option("--point", opts->point,
                  "Where FDE and ADE are measured: centre (the box centres, the paper's location) or top-left (the "
                  "top-left corners, as the authors' released evaluation code does); the easy / challenging split "
                  "follows ConstAccel's FDE at the same point")
      ->check(CLI::IsMember({"centre", "top-left"}))
      ->capture_default_str();
  cmd->add_option("--samples", opts->samples,
                  "Many futures: K samples per window of the sampling models (CVAE-*), their best-of-K figures (minADE@K, "
                  "minFDE@K), the mean FDE of one sample, KDE-NLL and the coverage of the 50% and 90% regions, on easy, "
                  "challenging and all cases; the deterministic models as their best of 1. Default: 20 when a sampling "
                  "model is evaluated, none otherwise; 0: none")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--kde-samples", opts->kde_samples,
                  "Futures per window of a sampling model for KDE-NLL and the regions (at least --samples are drawn)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--kde-windows", opts->kde_windows,
                  "KDE-NLL and the regions on a random sample of this many test windows when there are more (drawn with "
                  "--sample-seed, the same for every model); the best-of figures still on all, from --samples futures "
                  "each. The KDE's futures are most of the work: 0 measures the density on every window")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--sample-seed", opts->sample_seed, "Seed of the sampled futures (the same for every run)")
      ->capture_default_str();
  cmd->add_option("--json", opts->json_path, "Also write the table as JSON to this file (with the fvl version and commit)");
  cmd->add_option("--plots", opts->plots_dir,
                  "Write pictures here: error against horizon per model (all, easy, challenging), IoU against "
                  "horizon, Table II as table.png and, with sampled futures, the reliability diagram of their regions "
                  "(reliability.png; without --plots it goes beside --json), each PNG and SVG");
  cmd->callback([opts] { run(*opts); });
});

}  // namespace
}  // namespace cmd_eval
}  // namespace fvl::cli

// fvl train: trains a learned model (RNN-ED-X/XE/XO/XOE, Conv1D) on a track store or a KITTI
// folder, writing a run folder that `fvl eval --checkpoints` reads and `--resume` continues.
#include <functional>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/core/threads.hpp"
#include "fvl/data/dataset.hpp"
#include "fvl/models/registry.hpp"
#include "options.hpp"
#include "fvl/models/precision.hpp"
#include "fvl/train/distributed.hpp"
#include "fvl/train/ego_train.hpp"
#include "fvl/train/jitter.hpp"
#include "fvl/train/run.hpp"

namespace fvl::cli {
namespace cmd_train {
namespace {

namespace fs = std::filesystem;

// --ego-model as the run records it: a checkpoint path made absolute (a resumed run may start in
// another folder), or the name of a predictor that needs no file.
std::string ego_model_spec(const std::string& s) {
  return s == kConstantVelocityEgoName ? s : fs::absolute(s).lexically_normal().string();
}

struct TrainArgs {
  DataOptions data;
  std::string model, out, select = "rmse", loss = "euclidean", init, ego = "planned", ego_model, arch = "fvl", box_input = "position", precision = "fp32";
  int epochs = 40, batch = 64, hidden = 0, past = 10, future = 10, stride = 1;
  double lr = 0.0005, val_fraction = 0.15;
  std::uint64_t seed = 0;
  std::int64_t max_windows = 0;
  bool flip = false, resume = false, overwrite = false;
  BoxJitter jitter;  ///< --jitter, --jitter-size, --jitter-outliers, --jitter-outlier-scale, --jitter-share, --jitter-seed
  double dist_timeout = 300;
  CvaeSettings cvae;  ///< --latent, --kl-weight, --train-samples (the CVAE family's keys)
  std::string spread = "auto";  ///< --spread: auto (chosen on the held-out windows) or a number
};

// --spread: 0 for auto, else the positive number given.
double spread_option(const std::string& s) {
  if (s == "auto") return 0;
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size() && v > 0 && std::isfinite(v)) return v;
  } catch (const std::exception&) {
  }
  throw InputError("--spread", fmt::format("'{}' is neither auto nor a positive number", s));
}

// Paths made absolute: a resumed run may start in another folder.
std::string absolute_path(const std::string& p) { return p.empty() ? p : fs::absolute(p).lexically_normal().string(); }

nlohmann::json filter_json(const DataOptions& d) {
  nlohmann::json j = {{"classes", d.classes}, {"max_truncation", d.max_truncation}, {"max_occlusion", d.max_occlusion},
                      {"sequences", d.sequences}};
  // Only when given: the config.json of a run on label_02/ stays as it was.
  if (!d.tracks.empty()) {
    std::vector<std::string> tracks;
    for (const auto& t : d.tracks) tracks.push_back(absolute_path(t));
    j["tracks"] = tracks;
  }
  if (!d.oxts.empty()) j["oxts"] = absolute_path(d.oxts);
  return j;
}

DataOptions filter_from_json(const nlohmann::json& j, const std::string& path) {
  DataOptions d;
  d.path = path;
  d.classes = j.value("classes", d.classes);
  d.max_truncation = j.value("max_truncation", d.max_truncation);
  d.max_occlusion = j.value("max_occlusion", d.max_occlusion);
  d.sequences = j.value("sequences", d.sequences);
  d.tracks = j.value("tracks", d.tracks);
  d.oxts = j.value("oxts", d.oxts);
  return d;
}

// A resumed run's data filters with those given on the command line again (the run's own check
// refuses any that differ).
DataOptions given_filters(DataOptions filter, const DataOptions& a, const CLI::App& cmd) {
  const auto given = [&cmd](const char* name) { return cmd.get_option(name)->count() > 0; };
  if (given("--classes")) filter.classes = a.classes;
  if (given("--max-truncation")) filter.max_truncation = a.max_truncation;
  if (given("--max-occlusion")) filter.max_occlusion = a.max_occlusion;
  if (given("--sequences")) filter.sequences = a.sequences;
  if (given("--tracks")) filter.tracks = a.tracks;
  if (given("--oxts")) filter.oxts = a.oxts;
  return filter;
}

std::string join(const std::vector<std::string>& v) {
  if (v.empty()) return "none";
  return fmt::format("{}", fmt::join(v, " "));
}

void train(const TrainArgs& a, const CLI::App& cmd, const std::shared_ptr<Collective>& comm);

// The box jitter of the command line: --jitter-size as --jitter and --jitter-seed as the run's
// `seed` unless given.
BoxJitter jitter_option(const TrainArgs& a, const std::function<bool(const char*)>& given, std::uint64_t seed) {
  BoxJitter j = a.jitter;
  if (!given("--jitter-size")) j.size = j.centre;
  if (!given("--jitter-seed")) j.seed = seed;
  return j;
}

bool jitter_given(const std::function<bool(const char*)>& given) {
  for (const char* o : {"--jitter", "--jitter-size", "--jitter-outliers", "--jitter-outlier-scale", "--jitter-share", "--jitter-seed"})
    if (given(o)) return true;
  return false;
}

// The CVAE family's keys given on the command line (--latent, --kl-weight, --train-samples).
void apply_cvae_options(CvaeSettings& to, const TrainArgs& a, const std::function<bool(const char*)>& given) {
  if (given("--latent")) to.latent = a.cvae.latent;
  if (given("--kl-weight")) to.kl_weight = a.cvae.kl_weight;
  if (given("--train-samples")) to.train_samples = a.cvae.train_samples;
}

// A run stopped (Ctrl-C) after a whole epoch says how to continue it.
template <class F>
auto resume_hint_on_stop(const fs::path& out, F&& train) {
  try {
    return train();
  } catch (const Stopped& e) {
    if (!fs::exists(out / "last.pt")) throw;
    throw Stopped(e.signal(), fmt::format("{}: continue with fvl train --resume --out {}", e.what(), out.string()));
  }
}

// Whether `config`'s family has the configuration key "arch" (it writes it when not the default).
bool takes_arch(ModelConfig config) {
  config.arch = RnnEdArch::Keras;
  return config.to_json().contains("arch");
}

// Whether `config`'s family has the configuration key "box_input".
bool takes_box_input(ModelConfig config) {
  config.box_input = BoxInput::PositionVelocity;
  return config.to_json().contains("box_input");
}

// "RNN-ED models (x, xe, xo, xoe)": the models that take --arch.
std::string arch_models() {
  std::vector<ModelName> models;
  for (const ModelName& m : registered_models({ModelRole::Learned}))
    if (takes_arch(m.family->defaults(m.member))) models.push_back(m);
  if (models.empty()) return "no model";
  return models.front().family->name() + " models (" + model_names(models, ", ") + ")";
}

// "cvae-x, cvae-xe, cvae-xo or cvae-xoe": the models with a latent (the keys of --latent).
std::string cvae_models() {
  std::vector<ModelName> models;
  for (const ModelName& m : registered_models({ModelRole::Learned}))
    if (m.family->defaults(m.member).to_json().contains("latent")) models.push_back(m);
  return model_names(models);
}

// "RNN-ED 512, Conv1D 128, Ego-GRU 64": each learned family's width without --hidden.
std::string hidden_defaults() {
  std::vector<std::string> items;
  for (const ModelFamily* f : model_families())
    if (f->default_hidden() > 0) items.push_back(fmt::format("{} {}", f->name(), f->default_hidden()));
  return fmt::format("{}", fmt::join(items, ", "));
}

// `--model ego`: the future ego-motion predictor (train/ego_train.hpp), one sample per video
// time step. Options not given take the ego model's defaults (hidden 64, lr 0.001, 30 epochs); a
// resumed run keeps its settings (options given again must agree), except --epochs.
void train_ego(const TrainArgs& a, const CLI::App& cmd) {
  const auto given = [&cmd](const char* name) { return cmd.get_option(name)->count() > 0; };
  for (const char* o : {"--init", "--ego", "--ego-model", "--select", "--loss", "--max-windows", "--arch", "--box-input", "--precision", "--latent",
                        "--kl-weight", "--train-samples", "--spread", "--jitter", "--jitter-size", "--jitter-outliers",
                        "--jitter-outlier-scale", "--jitter-share", "--jitter-seed"})
    if (given(o)) throw InputError(o, "not an option of --model ego");
  EgoRunConfig config;
  if (a.resume) {
    config = read_ego_run_config(a.out);
    if (given("--data")) config.data = absolute_path(a.data.path);
    config.data_filter = filter_json(given_filters(filter_from_json(config.data_filter, config.data), a.data, cmd));
  } else {
    if (a.data.path.empty()) throw InputError("--data", "required: a track store or a KITTI folder with ego poses");
    config.data = absolute_path(a.data.path);
    config.data_filter = filter_json(a.data);
  }
  if (given("--hidden")) config.model.hidden = a.hidden;
  if (!a.resume || given("--past")) config.model.past = a.past;
  if (!a.resume || given("--future")) config.model.future = a.future;
  EgoTrainOptions& options = config.train;
  if (given("--epochs")) options.epochs = a.epochs;
  if (given("--lr")) options.lr = a.lr;
  if (!a.resume || given("--batch")) options.batch = a.batch;
  if (!a.resume || given("--seed")) options.seed = a.seed;
  if (!a.resume || given("--val-fraction")) options.val_fraction = a.val_fraction;
  if (!a.resume || given("--stride")) options.stride = a.stride;
  if (!a.resume || given("--flip")) options.flip = a.flip;
  const DataOptions data_options = filter_from_json(config.data_filter, config.data);
  const TrackSet set = load_data(data_options, data_options.dataset());
  const EgoTrainingData data = prepare_ego_training_data(set, config.model, options, config.data);
  std::printf("%s on %s: the camera car's future ego-motion E from its past %d poses\n",
              config.model.describe().c_str(), config.data.c_str(), config.model.past);
  std::printf("  train:      %lld samples (one per video time step%s) of %zu videos\n",
              static_cast<long long>(data.train.size()), options.flip ? ", and their mirror images" : "",
              data.train_videos.size());
  std::printf("  validation: %lld samples of %zu videos: %s\n", static_cast<long long>(data.val.size()),
              data.val_videos.size(), join(data.val_videos).c_str());
  std::printf("  Adam lr %g, batch %d, %d epochs, seed %llu, %d threads\n", options.lr, options.batch, options.epochs,
              static_cast<unsigned long long>(options.seed), compute_threads());
  std::fflush(stdout);
  RunControl control;
  control.resume = a.resume;
  control.overwrite = a.overwrite;
  const fs::path out = a.out;
  const EgoRunResult r = resume_hint_on_stop(out, [&] { return train_ego_run(out, config, data, control); });
  if (r.resumed_from > 0) std::printf("resumed after epoch %d\n", r.resumed_from);
  const EgoEpoch& b = r.history.at(static_cast<std::size_t>(r.best_epoch - 1));
  std::printf("best epoch %d of %zu: validation loss %.5f, at +%d frames %.2f deg yaw, %.2f m position (train loss "
              "%.5f)\n",
              r.best_epoch, r.history.size(), b.val_loss, config.model.future, b.val_yaw_deg, b.val_pos_m, b.train_loss);
  std::printf("wrote %s/best.pt (best model), %s/last.pt, %s/loss.csv, %s/config.json\n", a.out.c_str(), a.out.c_str(),
              a.out.c_str(), a.out.c_str());
  std::printf("evaluate: fvl eval --data %s --ego-model %s (the ego-motion table); use: --ego predicted --ego-model %s\n",
              config.data.c_str(), a.out.c_str(), a.out.c_str());
}

/// Data-parallel when a launcher (torchrun, mpirun, srun) started more than one rank (train/distributed.hpp).
void run(const TrainArgs& a, const CLI::App& cmd) {
  const auto m = find_model(a.model);
  // A resumed run is of the family its folder holds.
  const bool ego = a.resume && a.model.empty() ? is_ego_run_folder(a.out) : m && m->family->role() == ModelRole::EgoMotion;
  if (ego) return train_ego(a, cmd);
  const DistributedEnv env = distributed_env_from_environment();
  if (!env.distributed()) return train(a, cmd, nullptr);
  const auto timeout = std::chrono::milliseconds(static_cast<std::int64_t>(a.dist_timeout * 1000));
  const std::shared_ptr<Collective> comm = connect_process_group(env, timeout);
  // Only rank 0 talks; the others' errors still reach stderr.
  if (env.rank != 0) {
    set_progress_sink(nullptr);
    std::fflush(stdout);
    if (!std::freopen("/dev/null", "w", stdout)) throw std::runtime_error("cannot silence stdout of rank > 0");
  }
  std::printf("data-parallel: %d ranks (started by %s; Gloo, rendezvous %s:%d%s), this is rank %d (local rank %d)\n",
              env.world_size, env.launcher.c_str(), env.master_addr.c_str(), env.master_port,
              env.agent_store ? ", torchrun's store" : "", env.rank, env.local_rank);
  try {
    train(a, cmd, comm);
  } catch (const DistributedError&) {
    throw;
  } catch (const std::exception& e) {
    comm->report_failure(e.what());  // the other ranks name this one and quote it
    throw;
  }
}

void train(const TrainArgs& a, const CLI::App& cmd, const std::shared_ptr<Collective>& comm) {
  const fs::path out = a.out;
  const auto given = [&cmd](const char* name) { return cmd.get_option(name)->count() > 0; };
  RunConfig config;
  if (a.resume) {
    config = read_run_config(out);
    // A resumed run keeps its settings; options given again must agree (checked against the
    // checkpoint), except --epochs, which may extend a run.
    if (given("--init"))
      throw InputError("--init", "a resumed run continues from its own last.pt; --init starts a fresh run");
    if (given("--data")) config.data = fs::absolute(a.data.path).lexically_normal().string();
    config.data_filter = filter_json(given_filters(filter_from_json(config.data_filter, config.data), a.data, cmd));
    if (given("--model") || given("--hidden") || given("--past") || given("--future")) {
      const RnnEdArch arch = config.model.arch;
      const BoxInput box_input = config.model.box_input;
      const CvaeSettings cvae = config.model.cvae;
      config.model = ModelConfig::from_cli_name(given("--model") ? a.model : config.model.cli_name(),
                                                given("--hidden") ? a.hidden : config.model.hidden,
                                                given("--past") ? a.past : config.model.past,
                                                given("--future") ? a.future : config.model.future);
      config.model.arch = arch;
      config.model.box_input = box_input;
      config.model.cvae = cvae;
    }
    apply_cvae_options(config.model.cvae, a, given);
    if (given("--arch")) config.model.arch = parse_rnn_ed_arch(a.arch, "--arch");
    if (given("--box-input")) config.model.box_input = parse_box_input(a.box_input, "--box-input");
    if (given("--epochs")) config.train.epochs = a.epochs;
    if (given("--batch")) config.train.batch = a.batch;
    if (given("--lr")) config.train.lr = a.lr;
    if (given("--seed")) config.train.seed = a.seed;
    if (given("--select")) config.train.select = parse_selection(a.select, "--select");
    if (given("--loss")) config.train.loss = parse_loss(a.loss, "--loss");
    if (given("--precision")) config.train.precision = precision_option(a.precision);
    if (jitter_given(given)) config.train.jitter = jitter_option(a, given, config.train.seed);
    auto& d = config.data_options;
    if (given("--past")) d.spec.past = a.past;
    if (given("--future")) d.spec.future = a.future;
    if (given("--stride")) d.spec.stride = a.stride;
    if (given("--val-fraction")) d.val_fraction = a.val_fraction;
    if (given("--max-windows")) d.max_windows = a.max_windows;
    if (given("--flip")) d.flip = a.flip;
    if (given("--ego")) d.ego = parse_ego_source(a.ego, "--ego");
    if (given("--ego-model"))
      d.ego_model = ego_model_spec(a.ego_model);
  } else {
    if (a.data.path.empty()) throw InputError("--data", "required: a track store or a KITTI tracking folder");
    if (a.model.empty()) throw InputError("--model", "required: " + model_name_list({ModelRole::Learned}));
    config.data = fs::absolute(a.data.path).lexically_normal().string();
    config.data_filter = filter_json(a.data);
    // Without --hidden, the model's own width (Conv1D: Yagi's).
    config.model = ModelConfig::from_cli_name(a.model, given("--hidden") ? a.hidden : ModelConfig::defaults(a.model).hidden,
                                              a.past, a.future);
    config.model.arch = parse_rnn_ed_arch(a.arch, "--arch");
    config.model.box_input = parse_box_input(a.box_input, "--box-input");
    apply_cvae_options(config.model.cvae, a, given);
    config.train.epochs = a.epochs;
    config.train.batch = a.batch;
    config.train.lr = a.lr;
    config.train.seed = a.seed;
    config.train.select = parse_selection(a.select, "--select");
    config.train.loss = parse_loss(a.loss, "--loss");
    config.train.precision = precision_option(a.precision);
    config.train.jitter = jitter_option(a, given, a.seed);
    if (!a.init.empty()) config.init = fs::absolute(a.init).lexically_normal().string();
    config.data_options.spec = WindowSpec{config.model.horizon(), a.stride};  // the model's tau and delta
    config.data_options.val_fraction = a.val_fraction;
    config.data_options.max_windows = a.max_windows;
    config.data_options.flip = a.flip;
    config.data_options.ego = parse_ego_source(a.ego, "--ego");
    if (!a.ego_model.empty()) config.data_options.ego_model = ego_model_spec(a.ego_model);
    if (config.data_options.ego == EgoSource::Predicted && a.ego_model.empty())
      throw InputError("--ego predicted", "needs --ego-model FILE (an ego-motion predictor: fvl train --model ego)");
  }

  config.train.jitter.check("the box jitter");  // before the data is read
  if (config.model.arch != RnnEdArch::Fvl && !takes_arch(config.model))
    throw InputError("--arch", "an option of the " + arch_models() + ", not of " + config.model.display_name());
  if (config.model.box_input != BoxInput::Position && !takes_box_input(config.model))
    throw InputError("--box-input", "an option of RNN-ED and its sampling models, not of " + config.model.display_name());
  if (!config.model.to_json().contains("latent"))
    for (const char* o : {"--latent", "--kl-weight", "--train-samples", "--spread"})
      if (given(o)) throw InputError(o, "an option of the sampling models (" + cvae_models() + "), not of " + config.model.display_name());
  const double spread = spread_option(a.spread);  // before the data is read
  const DataOptions data_options = filter_from_json(config.data_filter, config.data);
  DatasetOptions dataset = data_options.dataset();
  dataset.needs_flow = config.model.reads_flow();
  const TrackSet set = load_data(data_options, dataset);
  const TrainingData data = prepare_training_data(set, config.data_options, config.train.seed, config.data);
  const std::string name = config.model.display_name();
  std::string arch = config.model.arch == RnnEdArch::Fvl ? "" : ", arch " + to_string(config.model.arch);
  if (config.model.box_input != BoxInput::Position) arch += ", box input " + to_string(config.model.box_input);
  if (config.model.to_json().contains("latent"))
    arch += fmt::format(", latent {}, KL weight {:g}, {} reconstruction{}", config.model.cvae.latent,
                        config.model.cvae.kl_weight, config.model.cvae.train_samples,
                        config.model.cvae.train_samples > 1 ? "s (best of them)" : "");
  std::printf("%s (hidden %d%s) on %s\n", name.c_str(), config.model.hidden, arch.c_str(), config.data.c_str());
  std::printf("  train:      %lld windows%s of %zu videos: %s\n", static_cast<long long>(data.train_windows),
              config.data_options.flip ? " (and their mirror images)" : "", data.train_videos.size(),
              join(data.train_videos).c_str());
  std::printf("  validation: %lld windows of %zu videos: %s\n", static_cast<long long>(data.val_windows),
              data.val_videos.size(), join(data.val_videos).c_str());
  std::printf("  Adam lr %g, batch %d, %d epochs, loss %s, seed %llu, best epoch by validation %s, %d threads, %s\n",
              config.train.lr, config.train.batch, config.train.epochs, to_string(config.train.loss).c_str(),
              static_cast<unsigned long long>(config.train.seed), to_string(config.train.select).c_str(),
              compute_threads(), precision_summary(config.train.precision).c_str());
  if (const BoxJitter& j = config.train.jitter; j.enabled())
    std::printf("  box jitter on the past boxes, fresh every epoch (the future boxes stay as they are): centre %g and "
                "log size %g of the box, %g%% outlier frames x%g, %g%% of the windows, seed %llu\n",
                j.centre, j.size, 100 * j.outliers, j.outlier_scale, 100 * j.share, static_cast<unsigned long long>(j.seed));
  if (comm)
    std::printf("  batch %d per rank x %d ranks = %d windows per step (the same steps as one process with --batch "
                "%d)\n",
                config.train.batch, comm->world_size(), config.train.batch * comm->world_size(),
                config.train.batch * comm->world_size());
  {
    const std::int64_t step = static_cast<std::int64_t>(config.train.batch) * (comm ? comm->world_size() : 1);
    const auto batches = mini_batches(data.train_windows * (config.data_options.flip ? 2 : 1), step);
    if (!batches.empty() && batches.back().second - batches.back().first > step)
      std::printf("  the last mini-batch of an epoch joins the one before: %lld windows (less than half a batch would "
                  "be left)\n",
                  static_cast<long long>(batches.back().second - batches.back().first));
  }
  if (config.model.reads_planned_ego())
    std::printf("  future ego-motion E: %s%s\n", to_string(config.data_options.ego).c_str(),
                config.data_options.ego == EgoSource::Predicted ? (" by " + config.data_options.ego_model).c_str() : "");
  if (!config.init.empty()) std::printf("  starting from the weights of %s\n", config.init.c_str());
  std::fflush(stdout);

  RunControl control;
  control.resume = a.resume;
  control.overwrite = a.overwrite;
  control.collective = comm;
  const RunResult r = resume_hint_on_stop(out, [&] { return train_run(out, config, data, control); });
  if (r.resumed_from > 0) std::printf("resumed after epoch %d\n", r.resumed_from);
  if (comm && r.all_reduce_steps > 0)
    std::printf("all-reduce of the gradients: %lld steps, %.2f ms per step (%zu buckets, %.2f MB), %.1f s in all\n",
                static_cast<long long>(r.all_reduce_steps), 1000 * r.all_reduce_seconds / r.all_reduce_steps,
                r.gradient_buckets, r.gradient_bytes / 1e6, r.all_reduce_seconds);
  if (r.best_epoch > 0 && !std::isfinite(r.best.val_rmse)) {
    std::printf("no validation windows (--val-fraction 0): best.pt is the last epoch, %d (train RMSE %.5f)\n",
                r.best_epoch, r.best.train_rmse);
  } else if (r.best_epoch > 0) {
    const EpochStats& b = r.best;
    std::printf("best epoch %d of %d: validation RMSE %.5f, ADE %.2f px, FDE %.2f px (train RMSE %.5f)\n",
                r.best_epoch, r.epochs, b.val_rmse, b.val_ade_px, b.val_fde_px, b.train_rmse);
  }
  // A sampling model's futures get their spread (rank 0 alone writes the folder).
  if ((!comm || comm->rank() == 0) && r.model && r.model->stochastic() && fs::exists(out / "best.pt")) {
    if (spread == 0 && data.val.size() == 0) {
      std::printf("no held-out windows to choose the spread of the futures on: they keep the spread they are drawn "
                  "with (1)\n");
    } else {
      const nlohmann::json c = set_run_spread(out, data.val, spread, config.train.precision, config.train.seed);
      if (spread > 0)
        std::printf("spread of the futures about the best guess: %g (given)\n", spread);
      else
        std::printf("spread of the futures about the best guess: %.3g, chosen on %lld held-out windows: their 90%% "
                    "region 1 s ahead holds %.1f%% of the true futures (%.1f%% as drawn)\n",
                    c.at("spread").get<double>(), c.at("windows").get<long long>(), 100 * c.at("coverage").get<double>(),
                    100 * c.at("coverage_drawn").get<double>());
    }
  }
  const std::string dir = out.string();
  std::printf("wrote %s/best.pt (best model), %s/last.pt (fvl train --resume --out %s), %s/loss.csv, %s/loss.png, "
              "%s/val_error.png\n",
              dir.c_str(), dir.c_str(), dir.c_str(), dir.c_str(), dir.c_str(), dir.c_str());
  if (out.filename() == config.model.cli_name()) {
    const std::string parent = out.parent_path().empty() ? "." : out.parent_path().string();
    std::printf("evaluate: fvl eval --data %s --models %s,%s --checkpoints %s\n", config.data.c_str(),
                model_name_list({ModelRole::Baseline}, ",").c_str(),
                config.model.cli_name().c_str(), parent.c_str());
  }
}

RegisterCommand reg(40, [](CLI::App& app) {
  auto args = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand(
      "train",
      "Train a learned model (Adam on the per-step Euclidean loss of the normalised offsets, or --loss rmse; the\n"
      "best validation epoch kept) into a run folder:\n"
      "best.pt, last.pt (resume), config.json, loss.csv, loss.png. The validation split is a seeded share\n"
      "of the TRAIN videos; test videos are never seen.");
  add_data_options(cmd, args->data);
  cmd->get_option("--data")->required(false);  // a resumed run knows its data
  cmd->add_option("--model", args->model,
                  model_name_list({ModelRole::Learned}) + "; or " + model_name_list({ModelRole::EgoMotion}) +
                      ": the future ego-motion predictor (from the past poses; lr 0.001, 30 epochs unless given)");
  cmd->add_option("--ego", args->ego,
                  "Future ego-motion E of -E models: planned (the recorded future poses, the paper's), predicted (the "
                  "ego-motion predictor of --ego-model, from the past poses) or none (zeros)")
      ->capture_default_str();
  cmd->add_option("--ego-model", args->ego_model, "The ego-motion predictor for --ego predicted: a checkpoint or run folder (fvl train --model ego), or constvel (constant velocity and yaw rate)");
  cmd->add_option("--out", args->out, "Run folder to write (eval: --checkpoints PARENT finds PARENT/<model>)")
      ->required();
  cmd->add_option("--epochs", args->epochs, "Epochs (the paper: 40)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--batch", args->batch, "Mini-batch size (an epoch's last mini-batch of less than half of it joins the one before)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--lr", args->lr, "Adam learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--arch", args->arch,
                  "RNN-ED's architecture: fvl (tanh GRUs, phi_Y(H) as the decoder's first input, a linear output) or "
                  "keras (as the authors' released Keras code: ReLU GRUs, a zero first decoder input, a tanh output; "
                  "docs/METHODS.md)")
      ->capture_default_str();
  cmd->add_option("--box-input", args->box_input,
                  "What RNN-ED's box encoder (and the CVAE's) reads each frame: position (the box, as in the paper) or "
                  "position+velocity (the box and its change since the frame before; docs/METHODS.md)")
      ->capture_default_str();
  const CvaeSettings cvae_defaults;
  cmd->add_option("--latent", args->cvae.latent,
                  fmt::format("Sampling models ({}): the size of the latent z (default {})", cvae_models(), cvae_defaults.latent))
      ->check(CLI::Range(1, 65536));
  cmd->add_option("--kl-weight", args->cvae.kl_weight,
                  fmt::format("Sampling models: the weight of KL(q || p) against the Euclidean reconstruction loss "
                              "(default {:g}; larger: samples closer together)",
                              cvae_defaults.kl_weight))
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--train-samples", args->cvae.train_samples,
                  fmt::format("Sampling models: reconstructions per window in training, the loss taking the best of "
                              "them (BiTraP's best-of-many; default {}: the standard CVAE loss)",
                              cvae_defaults.train_samples))
      ->check(CLI::Range(1, 65536));
  cmd->add_option("--spread", args->spread,
                  "Sampling models: the spread of the futures about the best guess, set in best.pt after training; "
                  "auto: chosen on the held-out videos so that the 90% region holds 90% of their true futures 1 s "
                  "ahead (docs/METHODS.md); a number: that spread (1: as drawn)")
      ->capture_default_str();
  cmd->add_option("--hidden", args->hidden, "GRU hidden size / Conv1D width (default: the model's own, " + hidden_defaults() + ")")
      ->check(CLI::PositiveNumber);
  add_horizon_options(cmd, args->past, args->future);
  cmd->add_option("--stride", args->stride, "Frames between consecutive windows")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed, "Seed of the weights, the shuffle and the validation split")
      ->capture_default_str();
  cmd->add_option("--val-fraction", args->val_fraction, "Share of the train videos held out for model selection")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 0.9));
  cmd->add_option("--max-windows", args->max_windows, "Use a seeded sample of at most N training (and validation) "
                                                      "windows; 0 = all")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--loss", args->loss,
                  "What Adam minimises: euclidean (the mean per-step Euclidean norm of the 4-d error of the "
                  "normalised offsets, as the authors' later code) or rmse (their RMSE)")
      ->capture_default_str();
  cmd->add_option("--init", args->init,
                  "Fine-tune: start from the weights of this checkpoint or run folder (the same --model and "
                  "--hidden), e.g. a model trained on the simulator rendered for your camera");
  cmd->add_option("--select", args->select, "Validation figure that picks the best epoch: rmse, ade or fde")
      ->capture_default_str();
  add_precision_option(cmd, args->precision);
  cmd->add_flag("--flip", args->flip, "Augment: add the mirror image of every training window");
  cmd->add_option("--jitter", args->jitter.centre,
                  "Augment: detector-like noise on the observed past boxes of every training window, drawn afresh "
                  "each epoch, the future boxes left as they are (the model learns to see through a tracker's "
                  "jitter): the std of each frame's centre noise, a share of the box's width and height; 0 = none. "
                  "Real trackers on KITTI: 0.013 (YOLOv3 + SORT), 0.007 (YOLOX + SORT); docs/METHODS.md")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--jitter-size", args->jitter.size, "Augment: the std of each frame's log width and log height noise (default: --jitter's value; YOLOv3 + SORT on KITTI: 0.016)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--jitter-outliers", args->jitter.outliers,
                  "Augment: the share of frames whose jitter is --jitter-outlier-scale times larger (a detection "
                  "off the car; YOLOv3 + SORT on KITTI: about 0.05)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--jitter-outlier-scale", args->jitter.outlier_scale, "Augment: an outlier frame's jitter over a normal frame's")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--jitter-share", args->jitter.share,
                  "Augment: the share of the training windows perturbed each epoch, the others left as they are (a "
                  "model that meets both smooth and jittery boxes learns to tell them apart)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--jitter-seed", args->jitter.seed, "Seed of the jitter (default: --seed); the noise of an epoch depends on it and the epoch alone, so a resumed run sees the same");
  cmd->add_flag("--resume", args->resume, "Continue the run in --out from its last.pt, with its settings");
  cmd->add_flag("--overwrite", args->overwrite, "Start over in an --out that holds a run");
  cmd->add_option("--dist-timeout", args->dist_timeout,
                  "Data-parallel (torchrun, mpirun, mpiexec or srun started the ranks): seconds a rendezvous or "
                  "a collective may wait for the other ranks before the job ends with an error naming the rank; "
                  "--batch is per rank")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->callback([args, cmd] { run(*args, *cmd); });
});

}  // namespace
}  // namespace cmd_train
}  // namespace fvl::cli

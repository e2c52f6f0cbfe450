// fvl demo: the whole paper on the built-in world, as the sequence of fvl commands a user would
// type. Each stage runs this same executable as a child process, so what the demo does is exactly
// what the printed commands do, and any stage can be re-run or changed by hand.
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/data/store.hpp"
#include "fvl/data/video_folder.hpp"
#include "fvl/models/registry.hpp"

extern char** environ;

namespace fvl::cli {
namespace cmd_demo {
namespace {

namespace fs = std::filesystem;

/// Sizes of one demo run; --full is the paper's experiment (HEV-I: 230 videos; 40 epochs, hidden 512).
///
/// The learned models train on the simulator's true features of `train_videos` further videos of
/// the same world (another seed, never rendered: they cost no rendering or extraction) and are
/// tested on the tracks extracted from the rendered test videos, as from a dashcam. Why: trained on
/// the 14 rendered training videos (2,433 windows; the paper: about 40,000) they overfit, and
/// RNN-ED-X was worse than Linear; with more videos it is ahead of both on the mean (docs/RESULTS.md).
struct DemoPlan {
  std::string out = "out/demo";
  bool full = false;
  int videos = 20;
  int train_videos = 100;  ///< never rendered; all on the train side (validation carved from them)
  int train_stride = 3;    ///< frames between training windows (neighbours at stride 1 differ by one frame)
  double min_seconds = 12, max_seconds = 20;
  int epochs = 40;
  int hidden = 128;
  int seed = 1;
  int seeds = 3;  ///< training runs per learned model (seeds 1 .. seeds): Table II gives mean and spread
  int jobs = 2;
  int train_jobs = 0;     ///< trainings run side by side, one thread each (0: one per core; 1: one at a time)
  int jpeg = 0;           ///< rendered frames as JPEG of this quality; 0: PNG (--full: 95)
  std::string precision;  ///< the learned models' matrix products: empty (fp32, nothing passed) or bf16
  /// Windows of the CVAEs' KDE-NLL and regions (fvl eval --kde-windows; 0: its default). --full:
  /// 1,000 of its 34,456: the KDE's 2,000 futures on every window would take each CVAE row about
  /// 1.8 hours on 2 cores.
  std::int64_t kde_windows = 0;
  /// The learned models to train and show (CLI names); empty: the demo's own (ModelFamily::Member::in_demo).
  std::vector<std::string> models;
  bool dry_run = false;
};

struct Stage {
  std::string name;
  std::vector<std::string> args;  ///< after the executable
  std::string what;               ///< one line for the user
  /// Fills `args` from what earlier stages wrote (the predict stage needs a rendered test video).
  std::function<void(Stage&)> prepare;
  /// A training's size, to start the largest first when trainings run side by side: its model's
  /// parameter count (a step's work grows with it; the ego predictor's is small).
  double cost = 0;
};

/// Parameters of an untrained `model` at `hidden`.
double parameter_count(const ModelName& model, int hidden) {
  torch::NoGradGuard no_grad;
  ModelConfig c = model.family->defaults(model.member);
  c.hidden = hidden;
  double n = 0;
  for (const auto& t : model.family->make(c)->parameters()) n += static_cast<double>(t.numel());
  return n;
}

std::string quote(const std::string& s) {
  if (s.find_first_of(" \t'\"$") == std::string::npos) return s;
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

void append(std::vector<std::string>& args, std::initializer_list<std::string> more) {
  args.insert(args.end(), more.begin(), more.end());
}

std::vector<std::string> concat(std::vector<std::string> head, std::initializer_list<std::string> tail) {
  append(head, tail);
  return head;
}

std::string command_line(const std::vector<std::string>& args) {
  std::string s = "fvl";
  for (const auto& a : args) s += " " + quote(a);
  return s;
}

/// Starts `self args...`; its stdout and stderr go to `log` (created anew, or appended to with
/// `append`) or, when `log` is empty, to ours. Returns its pid.
pid_t spawn_child(const std::string& self, const std::vector<std::string>& args, const fs::path& log = {},
                  bool append = false) {
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(self.c_str()));
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (!log.empty()) {
    const int flags = O_WRONLY | O_CREAT | (append ? O_APPEND : O_TRUNC);
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(), flags, 0644);
    posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  }
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, self.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error(fmt::format("cannot start {}: {}", self, std::strerror(rc)));
  return pid;
}

/// Waits for child `pid` (-1: any child); returns {its pid, its exit status (128 + signal if killed)}.
/// With `tick`, polls instead of blocking and calls it every few seconds meanwhile.
std::pair<pid_t, int> wait_child(pid_t pid, const std::function<void()>& tick = {}) {
  using namespace std::chrono_literals;
  int status = 0;
  auto ticked = std::chrono::steady_clock::now();
  for (;;) {
    const pid_t done = waitpid(pid, &status, tick ? WNOHANG : 0);
    if (done > 0)
      return {done, WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0)};
    if (done < 0 && errno != EINTR) throw std::runtime_error("waitpid failed");
    if (done == 0) {
      std::this_thread::sleep_for(50ms);
      if (std::chrono::steady_clock::now() - ticked >= 5s) {
        tick();
        ticked = std::chrono::steady_clock::now();
      }
    }
  }
}

/// A stage is done when its stamp holds the same command line: re-running the demo skips it,
/// changing an option redoes it and what depends on it: after a data stage (simulate, extract,
/// simulate-train) every later stage; after a training, the stages that are not trainings (eval,
/// predict), as the trainings depend on the data only. So a run with more --seeds trains only the
/// new seeds.
fs::path stamp_path(const DemoPlan& p, const Stage& s) { return fs::path(p.out) / ".stages" / (s.name + ".done"); }

bool stage_done(const DemoPlan& p, const Stage& s) {
  std::ifstream in(stamp_path(p, s));
  std::string line;
  return in && std::getline(in, line) && line == command_line(s.args);
}

/// A stage that was started and did not finish: its command line, then the seconds it has run,
/// rewritten every few seconds while it runs (so even a demo killed with it, by a reboot or
/// `kill -9`, leaves them). A re-run with the same command continues it (simulate and extract skip
/// the videos they finished, a training resumes from its last.pt) and counts those seconds in.
fs::path started_path(const DemoPlan& p, const Stage& s) {
  return fs::path(p.out) / ".stages" / (s.name + ".started");
}

/// Seconds an interrupted run of the same command already spent, or nullopt (none, or another command).
std::optional<double> interrupted_seconds(const DemoPlan& p, const Stage& s) {
  std::ifstream in(started_path(p, s));
  std::string line;
  if (!in || !std::getline(in, line) || line != command_line(s.args)) return std::nullopt;
  double seconds = 0;
  if (!(in >> seconds)) seconds = 0;  // killed before it could say
  return seconds;
}

void write_started(const DemoPlan& p, const Stage& s, std::optional<double> seconds) {
  write_file_atomic(started_path(p, s),
                    command_line(s.args) + "\n" + (seconds ? fmt::format("{:.1f}\n", *seconds) : std::string()));
}

/// The folder a stage writes as a whole, emptied before the stage (re)runs with another command: a
/// simulation with other settings must not leave stale videos, and extract would skip the videos
/// its store already has. Training runs use --overwrite; eval and predict replace their files.
std::optional<fs::path> stage_output(const DemoPlan& p, const Stage& s) {
  if (s.name == "simulate") return fs::path(p.out) / "sim";
  if (s.name == "simulate-train") return fs::path(p.out) / "sim-train";
  if (s.name == "extract") return fs::path(p.out) / "store";
  return std::nullopt;
}

/// The first test video (by name) that has rendered frames: pictures of what the models never saw.
std::string first_rendered_test_video(const fs::path& sim_dir) {
  const TrackSet set = read_track_store(sim_dir / "store");
  for (const VideoInfo& v : set.videos)
    if (v.split == Split::Test && fs::is_directory(sim_dir / "videos" / v.name / VideoFolder::kFrames)) return v.name;
  throw InputError((sim_dir / "store").string(), "no test video with rendered frames to draw predictions on");
}

/// The learned models the demo trains and shows, in the registry's order.
std::vector<ModelName> learned_models(const DemoPlan& p) {
  const std::vector<ModelName> all = registered_models({ModelRole::Learned});
  if (p.models.empty()) return demo_models(all);
  std::set<std::string> wanted;  // CLI names
  for (const auto& name : p.models) {
    const auto m = find_model(name);
    if (!m || std::none_of(all.begin(), all.end(), [&](const ModelName& a) { return a.cli() == m->cli(); }))
      throw InputError("--models", fmt::format("'{}' is not a learned model ({})", name, model_names(all)));
    wanted.insert(m->cli());
  }
  std::vector<ModelName> chosen;
  for (const ModelName& m : all)
    if (wanted.count(m.cli())) chosen.push_back(m);
  return chosen;
}

/// Whether the model reads the planned future ego-motion (its pred-E rows need the ego predictor).
bool plans_ego(const ModelName& m) { return m.family->inputs(m.family->defaults(m.member)).planned_ego; }

std::vector<Stage> make_stages(const DemoPlan& p) {
  const fs::path out = p.out;
  const std::string sim = (out / "sim").string(), train_sim = (out / "sim-train").string(),
                    store = (out / "store").string(), runs = (out / "runs").string();
  // Without further videos the models train on the rendered world's own extracted training videos.
  const std::string train_store = p.train_videos > 0 ? (out / "sim-train" / "store").string() : store;
  const std::string jobs = std::to_string(p.jobs), epochs = std::to_string(p.epochs),
                    hidden = std::to_string(p.hidden), seed = std::to_string(p.seed);
  auto num = [](double v) { return fmt::format("{:g}", v); };
  std::vector<Stage> st;
  st.push_back({"simulate",
                {"simulate", "--videos", std::to_string(p.videos), "--min-seconds", num(p.min_seconds),
                 "--max-seconds", num(p.max_seconds), "--seed", seed, "--jobs", jobs, "--out", sim},
                "render first-person videos of the intersection world, with noisy detections and true tracks", {}});
  if (p.jpeg > 0) append(st.back().args, {"--jpeg", std::to_string(p.jpeg)});
  st.push_back({"extract",
                {"extract", "--videos", (out / "sim" / "videos").string(), "--split-from", (out / "sim" / "store").string(),
                 "--dis-preset", "fast", "--ego", "vo", "--jobs", jobs, "--out", store},
                "from the rendered frames: SORT on the noisy detections, DIS flow, 5x5 ROI pooling, visual odometry "
                "(its scale from the car's speed in odometry.txt)", {}});
  if (p.train_videos > 0)
    st.push_back({"simulate-train",
                  {"simulate", "--videos", std::to_string(p.train_videos), "--min-seconds", num(p.min_seconds),
                   "--max-seconds", num(p.max_seconds), "--seed", std::to_string(p.seed + 1), "--train-fraction", "1",
                   "--no-render", "--no-stats", "--jobs", jobs, "--out", train_sim},
                  "the training set: true features of more videos of the same world (another seed; not rendered)",
                  {}});
  std::string run_sets;  // runs/seed1,runs/seed2,...: one set of run folders per training seed
  for (int k = 1; k <= p.seeds; ++k) run_sets += (k > 1 ? "," : "") + (fs::path(runs) / fmt::format("seed{}", k)).string();
  // Model by model, seed by seed.
  // Side by side, each training takes one core: two one-thread trainings do more per second than
  // one on two threads (docs/RESULTS.md, "The paper-sized run").
  std::vector<std::string> threads;
  if (p.train_jobs > 1) threads = {"--threads", "1"};
  const std::vector<ModelName> learned = learned_models(p);
  const auto trained = [&learned](const std::string& cli) {
    return std::any_of(learned.begin(), learned.end(), [&](const ModelName& m) { return m.cli() == cli; });
  };
  for (const ModelName& model : learned) {
    const std::string m = model.cli();
    const double cost = parameter_count(model, p.hidden);
    for (int k = 1; k <= p.seeds; ++k) {
      const fs::path set = fs::path(runs) / fmt::format("seed{}", k);
      st.push_back({fmt::format("train-{}-seed{}", m, k),
                    concat(threads, {"train", "--data", train_store, "--model", m, "--epochs", epochs, "--hidden", hidden,
                     "--stride", std::to_string(p.train_stride), "--seed", std::to_string(k), "--overwrite", "--out",
                     (set / m).string()}),
                    fmt::format("train {}, training seed {} of {} (Adam, lr 0.0005, batch 64; best epoch on held-out "
                                "videos)",
                                m, k, p.seeds),
                    {}, cost});
      if (!p.precision.empty()) append(st.back().args, {"--precision", p.precision});
    }
  }
  // The future ego-motion predictor, one per seed: what feeds RNN-ED-XE/XOE in a car without a
  // planner (Table II's pred-E rows). After the box models, which do not depend on it.
  std::string ego_runs;
  const bool ego = std::any_of(learned.begin(), learned.end(), plans_ego);
  for (int k = 1; ego && k <= p.seeds; ++k) {
    const std::string dir = (fs::path(runs) / fmt::format("seed{}", k) / "ego").string();
    ego_runs += (k > 1 ? "," : "") + dir;
    st.push_back({fmt::format("ego-seed{}", k),
                  concat(threads, {"train", "--data", train_store, "--model", registered_models({ModelRole::EgoMotion}).at(0).cli(),
                          "--seed", std::to_string(k), "--overwrite", "--out", dir}),
                  fmt::format("train the future ego-motion predictor (Ego-GRU) on the training drives' poses, seed {} "
                              "of {}",
                              k, p.seeds),
                  {}});
  }
  std::vector<ModelName> shown = demo_models(registered_models({ModelRole::Baseline}));
  shown.insert(shown.end(), learned.begin(), learned.end());
  // Each model against RNN-ED-X, or the first learned one when X is not among them.
  std::vector<std::string> eval{"eval", "--data", store, "--models", model_names(shown, ","), "--checkpoints", run_sets};
  if (ego) append(eval, {"--ego", "planned,predicted,none", "--ego-model", ego_runs});
  append(eval, {"--compare", trained("x") ? std::string("x") : learned.front().cli(), "--online-drift", "--json",
                (out / "eval.json").string(), "--plots", (out / "plots").string()});
  st.push_back({"eval", eval,
                "Table II on the test videos extracted from frames: Easy / Challenging / All, FDE / ADE / FIOU, mean ± "
                "std over the training seeds; the -E models with the planned, the predicted (seed k's ego predictor) "
                "and no future ego-motion; each model against RNN-ED-X with a paired bootstrap interval; the ego "
                "predictor's own error; how far the online Streaming mode drifts from the window model",
                {}});
  if (!p.precision.empty()) append(st.back().args, {"--precision", p.precision});
  if (p.kde_windows > 0) append(st.back().args, {"--kde-windows", std::to_string(p.kde_windows)});
  // Drawn: RNN-ED-XOE and Conv1D (the paper's Fig. 4), those of them that are trained, else the
  // first learned model.
  std::vector<std::string> drawn;
  for (const char* m : {"xoe", "conv1d"})
    if (trained(m)) drawn.push_back(m);
  if (drawn.empty()) drawn.push_back(learned.front().cli());
  std::vector<std::string> drawn_names;
  for (const auto& m : drawn) drawn_names.push_back(find_model(m)->display());
  Stage predict{"predict", {}, fmt::format("draw past boxes, the predictions of {} and the true future on a test video",
                                           fmt::join(drawn_names, " and ")), {}};
  predict.prepare = [p, runs, drawn](Stage& s) {
    const fs::path sim_dir = fs::path(p.out) / "sim";
    const std::string video = first_rendered_test_video(sim_dir);
    const fs::path v = sim_dir / "videos" / video;
    s.args = {"predict", "--frames", (v / VideoFolder::kFrames).string(), "--detections",
              (v / VideoFolder::kDetections).string(), "--truth", (v / VideoFolder::kTruth).string(), "--poses",
              (v / VideoFolder::kEgoPoses).string()};
    for (const auto& m : drawn) append(s.args, {"--model", (fs::path(runs) / "seed1" / m).string()});
    append(s.args, {"--last", "150", "--best-frames", "3", "--png-every", "10", "--out",
                    (fs::path(p.out) / "predictions" / video).string()});
    if (!p.precision.empty()) append(s.args, {"--precision", p.precision});
  };
  st.push_back(predict);
  return st;
}

/// A box model's training (train-*) or the ego predictor's (ego-*); with --train-jobs, side by side.
bool is_box_training(const Stage& s) { return s.name.rfind("train-", 0) == 0; }
bool is_training(const Stage& s) { return is_box_training(s) || s.name.rfind("ego-", 0) == 0; }

/// How a stage starts: afresh, or continuing a run of the same command that stopped.
struct StageStart {
  std::vector<std::string> args;  ///< what runs: the stage's command, with --resume to continue a training
  double before = 0;              ///< seconds the earlier run spent
  bool continued = false;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
  /// Seconds the stage has run, the earlier run's included.
  double took() const {
    return before + std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  }
};

/// A data stage continues in the folder it writes; a training, from the last.pt of its --out (a
/// training stopped before its first epoch ended has none and starts over).
StageStart stage_start(const DemoPlan& p, const Stage& s) {
  const std::optional<double> before = interrupted_seconds(p, s);
  if (before && stage_output(p, s)) return {s.args, *before, true};
  if (before && is_training(s)) {
    const auto out = std::find(s.args.begin(), s.args.end(), "--out");
    if (out != s.args.end() && out + 1 != s.args.end() && fs::exists(fs::path(*(out + 1)) / "last.pt"))
      return {concat(s.args, {"--resume"}), *before, true};
  }
  return {s.args, 0, false};
}

/// Says how stage `s` starts, clears its stamp (and, for a fresh start, its output folder) and
/// writes its .started stamp: what both the one-at-a-time and the side-by-side runs do first.
StageStart begin_stage(const DemoPlan& p, const Stage& s) {
  const StageStart start = stage_start(p, s);
  const std::optional<fs::path> dir = stage_output(p, s);
  if (start.continued && dir)
    std::printf("  continuing the run of this stage that stopped after %s (%s keeps what it finished)\n",
                format_duration(start.before).c_str(), dir->c_str());
  else if (start.continued)
    std::printf("  continuing the run of this stage that stopped after %s, from its last.pt: $ %s\n",
                format_duration(start.before).c_str(), command_line(start.args).c_str());
  std::fflush(stdout);
  std::error_code ec;
  fs::remove(stamp_path(p, s), ec);
  if (dir && !start.continued) fs::remove_all(*dir);
  write_started(p, s, start.continued ? std::optional(start.before) : std::nullopt);
  return start;
}

/// Seconds a finished stage took, from its stamp (0 when there is none).
double stage_seconds(const fs::path& out, const std::string& stage) {
  std::ifstream in(out / ".stages" / (stage + ".done"));
  std::string command;
  double seconds = 0;
  if (in && std::getline(in, command) && (in >> seconds)) return seconds;
  return 0;
}

/// How long `plan` will take here, scaled from the stages of an earlier quick run on this machine:
/// simulation and extraction grow with the frames, training with frames x epochs x hidden^2 (the
/// GEMMs dominate at these sizes; an upper estimate from a small hidden size).
void print_estimate(const DemoPlan& plan, const DemoPlan& quick) {
  const fs::path qout = quick.out;
  const double frames = plan.videos * (plan.min_seconds + plan.max_seconds) / 2,
               qframes = quick.videos * (quick.min_seconds + quick.max_seconds) / 2;
  // Training videos: the further unrendered ones, else the rendered world's 70% training split.
  auto train_frames = [](const DemoPlan& d) {
    return (d.train_videos > 0 ? d.train_videos : 0.7 * d.videos) * (d.min_seconds + d.max_seconds) / 2 / d.train_stride;
  };
  // The ego predictor's samples are every frame of the training drives (its own epochs, stride 1).
  const double ego = train_frames(plan) * plan.train_stride / (train_frames(quick) * quick.train_stride);
  const double data = frames / qframes,
               learn = train_frames(plan) / train_frames(quick) * plan.epochs / quick.epochs *
                       std::pow(double(plan.hidden) / quick.hidden, 2);
  double total = 0, training = 0;
  bool complete = true;
  for (const auto& s : make_stages(quick)) {
    const double t = stage_seconds(qout, s.name);
    complete = complete && t > 0;
    if (is_box_training(s))
      training += t * learn;
    else
      total += t * (s.name.rfind("ego-", 0) == 0 ? ego : s.name == "predict" ? 1.0 : data);
  }
  // Each training's stamp has its own time; side by side, train_jobs of them share the wall clock
  // (assuming the quick run ran its trainings as this one will).
  total += training / std::max(1, plan.train_jobs);
  if (!complete) {
    std::printf("  No finished quick run in %s to time this machine by: run `fvl demo` first for an estimate.\n",
                qout.c_str());
    return;
  }
  std::printf("  Estimated from the quick run in %s on this machine: at most about %s (%.0fx the data, %.0fx the "
              "training work, scaled by hidden^2, which overstates it for small hidden sizes).\n",
              qout.c_str(), format_duration(total).c_str(), data, learn);
}


/// The stage finished after `took` seconds: its stamp, so a re-run skips it.
void finish_stage(const DemoPlan& plan, const Stage& s, double took) {
  write_file_atomic(stamp_path(plan, s), command_line(s.args) + "\n" + fmt::format("{:.1f} s\n", took));
  std::error_code ec;
  fs::remove(started_path(plan, s), ec);
}

[[noreturn]] void stage_failed(const Stage& s, int rc, const std::string& where) {
  // The stage saw the same Ctrl-C (the terminal signals the whole process group) and stopped.
  if (stop_requested())
    throw Stopped(stop_signal(), fmt::format("during stage '{}' ({}): run fvl demo again to continue from it", s.name,
                                             command_line(s.args)));
  throw std::runtime_error(fmt::format("demo stage '{}' failed (exit {}){}; re-run `{}` to see why, or run "
                                       "`fvl demo` again to continue from this stage",
                                       s.name, rc, where, command_line(s.args)));
}

/// Runs stage `i` in the foreground (its output is ours).
void run_stage(const DemoPlan& plan, const std::string& self, std::vector<Stage>& stages, std::size_t i,
               double elapsed) {
  const Stage& s = stages[i];
  std::printf("\n[%zu/%zu] %s (%s so far): %s\n  $ %s\n", i + 1, stages.size(), s.name.c_str(),
              format_duration(elapsed).c_str(), s.what.c_str(), command_line(s.args).c_str());
  const StageStart start = begin_stage(plan, s);
  const int rc = wait_child(spawn_child(self, start.args), [&] { write_started(plan, s, start.took()); }).second;
  const double took = start.took();
  if (rc != 0) {
    write_started(plan, s, took);
    stage_failed(s, rc, "");
  }
  finish_stage(plan, s, took);
  std::printf("  %s took %s\n", s.name.c_str(), format_duration(took).c_str());
}

/// Runs the stages `group` (trainings), plan.train_jobs at a time, each writing its output to
/// OUT/logs/<stage>.log. A failure lets the running ones finish and starts no more.
void run_side_by_side(const DemoPlan& plan, const std::string& self, std::vector<Stage>& stages,
                      const std::vector<std::size_t>& group, double elapsed) {
  const fs::path logs = fs::path(plan.out) / "logs";
  fs::create_directories(logs);
  std::printf("\n[%zu-%zu/%zu] %zu trainings (%s so far), %d side by side, one thread each; their output goes to "
              "%s/<stage>.log\n",
              group.front() + 1, group.back() + 1, stages.size(), group.size(), format_duration(elapsed).c_str(),
              plan.train_jobs, logs.c_str());
  std::fflush(stdout);
  // The largest first: the last to start is then a small one, and both cores stay busy to the end.
  std::vector<std::size_t> order = group;
  std::stable_sort(order.begin(), order.end(),
                   [&stages](std::size_t a, std::size_t b) { return stages[a].cost > stages[b].cost; });
  struct Running {
    std::size_t stage;
    StageStart start;
  };
  std::map<pid_t, Running> running;
  std::size_t next = 0;  // in group
  std::optional<std::pair<std::size_t, int>> failed;  // the first stage that failed, and its exit status
  Progress bar("trainings", static_cast<std::int64_t>(group.size()), "runs");
  while (next < group.size() || !running.empty()) {
    while (!failed && !stop_requested() && next < group.size() && static_cast<int>(running.size()) < plan.train_jobs) {
      const std::size_t k = order[next];
      const Stage& s = stages[k];
      std::printf("  [%zu/%zu] %s: %s\n    $ %s\n", k + 1, stages.size(), s.name.c_str(), s.what.c_str(),
                  command_line(s.args).c_str());
      const StageStart start = begin_stage(plan, s);
      // A continued training adds to the log of its earlier epochs.
      running[spawn_child(self, start.args, logs / (s.name + ".log"), start.continued)] = {k, start};
      ++next;
    }
    if (running.empty()) break;
    const auto [pid, rc] = wait_child(-1, [&] {
      for (const auto& [_, r] : running) write_started(plan, stages[r.stage], r.start.took());
    });
    const auto it = running.find(pid);
    if (it == running.end()) continue;
    const Running r = it->second;
    running.erase(it);
    const Stage& s = stages[r.stage];
    const double took = r.start.took();
    if (rc == 0) {
      finish_stage(plan, s, took);
      bar.advance(1, s.name);
      std::printf("  %s took %s\n", s.name.c_str(), format_duration(took).c_str());
    } else {
      write_started(plan, s, took);
      if (!failed) failed = {{r.stage, rc}};
    }
  }
  bar.finish();
  if (failed) {
    const Stage& s = stages[failed->first];
    stage_failed(s, failed->second, fmt::format(", its output in {}", (logs / (s.name + ".log")).string()));
  }
}

/// Each stage's running time from its stamp, earlier runs of OUT included (what the paper-sized
/// run is measured by), and the wall clock of this run's side-by-side trainings, whose own times
/// overlap.
void print_stage_times(const DemoPlan& plan, const std::vector<Stage>& stages, double trainings_wall) {
  std::printf("\nRunning time per stage (wall clock; a stage continued after a stop counts both runs; from %s):\n",
              (fs::path(plan.out) / ".stages").c_str());
  double sum = 0;
  for (const auto& s : stages) {
    const double t = stage_seconds(plan.out, s.name);
    sum += t;
    std::printf("  %-28s %s%s\n", s.name.c_str(), t > 0 ? format_duration(t).c_str() : "-",
                plan.train_jobs > 1 && is_training(s) ? "  (side by side)" : "");
  }
  if (trainings_wall > 0)
    std::printf("  %-28s %s for the trainings that ran in this run, %d side by side\n", "wall clock",
                format_duration(trainings_wall).c_str(), plan.train_jobs);
  std::printf("  %-28s %s\n", plan.train_jobs > 1 ? "sum (trainings overlap)" : "sum", format_duration(sum).c_str());
}

void run(const DemoPlan& plan) {
  auto stages = make_stages(plan);
  const std::string self = fvl::program_path().string();
  std::printf("fvl demo: %s run in %s (%zu stages)\n", plan.full ? "paper-sized" : "quick", plan.out.c_str(),
              stages.size());
  std::printf("  %d rendered videos of %g-%g s (the test set); training on the true features of %d more videos; %d "
              "epochs at hidden %d, %d training seeds per model.\n",
              plan.videos, plan.min_seconds, plan.max_seconds, plan.train_videos, plan.epochs, plan.hidden, plan.seeds);
  if (plan.full) print_estimate(plan, DemoPlan{});
  if (plan.dry_run) {
    for (const auto& s : stages)
      std::printf("  %s\n", s.prepare ? ("fvl " + s.name + " ... (on a test video, once the data exists)").c_str()
                                       : command_line(s.args).c_str());
    return;
  }
  const OutputLock lock(plan.out);
  fs::create_directories(fs::path(plan.out) / ".stages");
  const auto t0 = std::chrono::steady_clock::now();
  bool data_ran = false, training_ran = false;  // what this run redid: the stages after it depend on it
  double trainings_wall = 0;  // seconds this run spent in side-by-side trainings
  // Whether stage i is done and need not run again; says so.
  auto skip = [&](std::size_t i) {
    const Stage& s = stages[i];
    if (data_ran || (training_ran && !is_training(s)) || !stage_done(plan, s)) return false;
    std::printf("\n[%zu/%zu] %s: done in an earlier run, skipped (delete %s to redo)\n", i + 1, stages.size(),
                s.name.c_str(), stamp_path(plan, s).c_str());
    return true;
  };
  for (std::size_t i = 0; i < stages.size(); ++i) {
    auto& s = stages[i];
    if (s.prepare) s.prepare(s);
    if (skip(i)) continue;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (plan.train_jobs > 1 && is_training(s)) {  // this training and those right after it, side by side
      std::vector<std::size_t> group{i};
      while (i + 1 < stages.size() && is_training(stages[i + 1]))
        if (!skip(++i)) group.push_back(i);
      if (group.size() > 1) {
        const auto started = std::chrono::steady_clock::now();
        run_side_by_side(plan, self, stages, group, elapsed);
        trainings_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      } else
        run_stage(plan, self, stages, group[0], elapsed);
      training_ran = true;
      continue;
    }
    run_stage(plan, self, stages, i, elapsed);
    (is_training(s) ? training_ran : data_ran) = true;
  }
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  print_stage_times(plan, stages, trainings_wall);
  const fs::path out = plan.out;
  std::printf(
      "\nfvl demo finished in %s. Where everything went:\n"
      "  %-28s rendered videos: frames, detections.txt, gt.txt, ego poses, camera.json\n"
      "  %-28s dataset statistics (paper Fig. 3) as PNG/SVG\n"
      "  %-28s tracks extracted from the frames (test set of the table)\n"
      "  %-28s one run folder per training seed and model: best.pt, loss.csv, loss.png\n"
      "  %-28s Table II as JSON\n"
      "  %-28s error against horizon per model, Table II as a picture\n"
      "  %-28s frames with past, predicted and true boxes (best/: the 3 that show the most), an animation\n"
      "Next: `fvl eval --help`, `fvl train --help`; `fvl demo --full` for the paper-sized experiment;\n"
      "`fvl eval --data KITTI/kitti-tracking` for the baselines on real KITTI tracks (docs/DATA.md: what to\n"
      "download).\n",
      format_duration(total).c_str(), (out / "sim/videos").c_str(), (out / "sim/stats").c_str(),
      (out / "store").c_str(), (out / "runs").c_str(), (out / "eval.json").c_str(), (out / "plots").c_str(),
      (out / "predictions").c_str());
}

RegisterCommand reg(90, [](CLI::App& app) {
  auto plan = std::make_shared<DemoPlan>();
  auto* cmd = app.add_subcommand(
      "demo",
      "The whole paper on the built-in world: simulate, extract features from the frames, train Conv1D, "
      "RNN-ED-X/XE/XO/XOE and the sampling CVAE-X/XOE, evaluate with Linear and ConstAccel (Table II, best-of-20 "
      "for the CVAE), draw predictions. Quick by default (over an hour on 2 cores, most of it the 21 trainings); "
      "--full is the paper-sized run. Stages already "
      "done with the same settings are skipped; a stopped one continues where it was (a training from its last "
      "finished epoch).");
  cmd->add_option("--out", plan->out, "Folder for everything the demo writes (--full: out/demo-full)")
      ->capture_default_str();
  cmd->add_flag("--full", plan->full,
                "Paper-sized: 230 videos of 10-60 s, 40 epochs, hidden 512 (hours; prints an estimate from the quick run)");
  auto* videos = cmd->add_option("--videos", plan->videos, "Videos to render and extract (the test set is their test split)")
                     ->check(CLI::Range(2, 100000));
  auto* train_videos =
      cmd->add_option("--train-videos", plan->train_videos,
                      "Further videos, not rendered, whose true features train the models (0: train on the rendered "
                      "videos' extracted training split)")
          ->check(CLI::NonNegativeNumber);
  cmd->add_option("--train-stride", plan->train_stride, "Frames between training windows")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  auto* epochs = cmd->add_option("--epochs", plan->epochs, "Training epochs per model")->check(CLI::PositiveNumber);
  auto* hidden = cmd->add_option("--hidden", plan->hidden, "GRU hidden size / Conv1D width")->check(CLI::PositiveNumber);
  auto* shortest = cmd->add_option("--min-seconds", plan->min_seconds, "Shortest video, seconds")->check(CLI::PositiveNumber);
  auto* longest = cmd->add_option("--max-seconds", plan->max_seconds, "Longest video, seconds")->check(CLI::PositiveNumber);
  cmd->add_option("--seed", plan->seed, "Seed of the world")->capture_default_str();
  cmd->add_option("--seeds", plan->seeds, "Training runs per learned model (training seeds 1 .. N); Table II gives "
                                          "their mean ± std")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  cmd->add_option("--jobs", plan->jobs, "Videos simulated/extracted in parallel")->capture_default_str();
  cmd->add_option("--train-jobs", plan->train_jobs,
                      "Trainings run side by side, one thread each, their output in OUT/logs/ (0: one per core; 1: "
                      "one at a time on all threads, its output shown)")
          ->check(CLI::NonNegativeNumber)
          ->capture_default_str();
  auto* jpeg = cmd->add_option("--jpeg", plan->jpeg,
                               "Render the frames as JPEG of this quality, not PNG (fvl simulate --jpeg; --full: 95)")
                   ->check(CLI::Range(1, 100));
  cmd->add_option("--precision", plan->precision,
                  "Matrix products of the learned models in training, evaluation and drawing: fp32, or bf16 "
                  "(fvl train --precision)")
      ->check(CLI::IsMember({"fp32", "bf16"}));
  cmd->add_option("--models", plan->models,
                  "The learned models to train and show, with the baselines (default: " +
                      model_names(demo_models(registered_models({ModelRole::Learned})), ",") +
                      "; the paper's five: conv1d,x,xe,xo,xoe)")
      ->delimiter(',');
  auto* kde = cmd->add_option("--kde-windows", plan->kde_windows,
                              "Test windows of the sampling models' KDE-NLL and regions (fvl eval --kde-windows; "
                              "--full: 1000)")
                  ->check(CLI::PositiveNumber);
  cmd->add_flag("--dry-run", plan->dry_run, "Print the commands and stop");
  auto* out = cmd->get_option("--out");
  cmd->callback([plan, videos, train_videos, epochs, hidden, out, shortest, longest, jpeg, kde] {
    if (plan->full) {  // the paper's sizes, unless given explicitly
      if (!*videos) plan->videos = 230;
      if (!*train_videos) plan->train_videos = 0;  // the paper's 161 training videos are enough
      if (!*epochs) plan->epochs = 40;
      if (!*hidden) plan->hidden = 512;
      if (!*out) plan->out = "out/demo-full";
      if (!*shortest) plan->min_seconds = 10;
      if (!*longest) plan->max_seconds = 60;
      if (!*jpeg) plan->jpeg = 95;
      if (!*kde) plan->kde_windows = 1000;
    }
    if (plan->precision == "fp32") plan->precision.clear();  // the default: nothing passed, as before
    if (plan->train_jobs == 0) plan->train_jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    if (plan->max_seconds < plan->min_seconds) throw InputError("--max-seconds", "is shorter than --min-seconds");
    run(*plan);
  });
});

}  // namespace
}  // namespace cmd_demo
}  // namespace fvl::cli

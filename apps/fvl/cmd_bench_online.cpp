// `fvl bench online`: per-frame latency of the online predictor with 1, 10 and 20 live tracks,
// RNN-ED at the paper's shapes (hidden 512, 10 + 10 frames), in both history modes (and the
// re-encoding alternative to Window's staggered states), fp32 and bf16 (--precision), beside the
// offline forward pass and the
// Python reference's prediction latency (bench/reference_rnn_ed.py, installed in share/fvl/bench) run in the same
// invocation. A benchmark: it prints figures, it asserts nothing.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "bench_support.hpp"
#include "command.hpp"
#include "options.hpp"
#include "reference_peer.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/threads.hpp"
#include "fvl/core/version.hpp"
#include "fvl/models/baselines.hpp"
#include "fvl/kernels/gemm.hpp"
#include "fvl/models/registry.hpp"
#include "fvl/models/rnn_ed.hpp"
#include "fvl/models/workload.hpp"
#include "fvl/online/online_predictor.hpp"

namespace fvl::cli {
namespace cmd_bench_online {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

struct OnlineBenchOptions {
  std::string variant = "xoe";
  int hidden = 512, past = 10, future = 10;
  int frames = 60, rounds = 3;
  int samples = 20;  // futures per track and frame of a sampling model
  bool reference = true, bf16 = true;
  std::string reference_script = (fvl::share_dir() / "bench" / "reference_rnn_ed.py").string();
  std::string json_path;
};

constexpr int kTrackCounts[] = {1, 10, 20};

// A camera stream with `n` vehicles in view the whole time, moving a little every frame.
struct Stream {
  std::vector<OnlineFrame> frames;
};

Stream make_stream(int n, int count, int delta) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 1);
  Stream s;
  std::vector<Box> boxes;
  for (int k = 0; k < n; ++k) boxes.push_back({100.0 + 50 * k, 300 + 5.0 * (k % 7), 80, 50});
  for (int f = 1; f <= count; ++f) {
    OnlineFrame fr;
    fr.number = f;
    for (int k = 0; k < n; ++k) {
      boxes[k].cx += 2 + noise(rng);
      boxes[k].cy += 0.3 * noise(rng);
      fr.tracks.push_back({k, boxes[k]});
      FlowFeature o;
      for (auto& c : o) c = float(3 * noise(rng));
      fr.flow.push_back(o);
    }
    for (int i = 1; i <= delta; ++i) fr.planned_ego.push_back({0.01 * i, 1.0 * i, 0.0});
    fr.ego_pose = Pose2{0.01 * f, 1.0 * f, 0};
    s.frames.push_back(std::move(fr));
  }
  return s;
}

// Mean ms per frame over the frames after the first 2 tau (every track then predicts); best of rounds.
double frame_ms(const std::shared_ptr<Predictor>& model, const OnlineOptions& options, const Stream& s, int warm,
                int rounds) {
  double best = 1e30;
  for (int r = 0; r < rounds; ++r) {
    OnlinePredictor online(model, options);
    for (int f = 0; f < warm; ++f) online.step(s.frames[f]);
    const auto start = Clock::now();
    for (std::size_t f = warm; f < s.frames.size(); ++f) online.step(s.frames[f]);
    best = std::min(best, std::chrono::duration<double, std::milli>(Clock::now() - start).count() /
                              double(s.frames.size() - warm));
  }
  return best;
}

void run(const OnlineBenchOptions& o) {
  const int threads = compute_threads();
  const auto config = ModelConfig::from_cli_name(o.variant, o.hidden, o.past, o.future);
  if (!config.family().streams())
    throw InputError("--variant", "the online benchmark times a streaming model: " + model_names(streaming_models()));
  if (o.frames < 1 || o.rounds < 1) throw InputError("--frames", "frames and rounds must be positive");
  const bool bf16 = o.bf16 && kernels::effective(kernels::Precision::Bf16) == kernels::Precision::Bf16;
  std::printf("fvl bench online: %s, hidden %d, %d past, %d future frames, %d threads, %s%s; %d timed frames per figure, best of %d\n",
              config.display_name().c_str(), o.hidden, o.past, o.future, threads,
              kernels::avx512() ? "AVX-512 kernels" : "BLAS kernels (no AVX-512)",
              bf16 ? ", AVX512-BF16" : o.bf16 ? " (no AVX512-BF16 here: no bf16 columns)" : "", o.frames, o.rounds);
  const double load_before = load_average();
  print_load(load_before);
  std::fflush(stdout);
  torch::manual_seed(0);
  auto model = std::make_shared<LearnedPredictor>(make_model(config));
  auto baseline = std::make_shared<ConstAccelBaseline>();
  const int warm = 2 * o.past;

  struct Column {
    std::string key, label;
    HistoryMode mode;
    bool reencode;
    kernels::Precision precision;
  };
  std::vector<Column> columns{{"streaming", "Streaming", HistoryMode::Streaming, false, kernels::Precision::Fp32},
                              {"window", "Window", HistoryMode::Window, false, kernels::Precision::Fp32},
                              {"window_reencode", "Window re-enc.", HistoryMode::Window, true, kernels::Precision::Fp32}};
  if (bf16) {
    columns.push_back({"streaming_bf16", "Streaming bf16", HistoryMode::Streaming, false, kernels::Precision::Bf16});
    columns.push_back({"window_bf16", "Window bf16", HistoryMode::Window, false, kernels::Precision::Bf16});
  }
  // A sampling model also draws K futures per track and frame, in both history modes.
  const bool sampling = model->stochastic() && o.samples > 0;
  if (sampling) {
    columns.push_back({"streaming_samples", fmt::format("Streaming + {} futures", o.samples), HistoryMode::Streaming, false,
                       kernels::Precision::Fp32});
    columns.push_back({"window_samples", fmt::format("Window + {} futures", o.samples), HistoryMode::Window, false,
                       kernels::Precision::Fp32});
  }
  Progress bar("bench online", int64_t(std::size(kTrackCounts)) * (columns.size() + 2) + (o.reference ? 1 : 0), "parts");
  json result;
  result["config"] = {{"model", config.display_name()}, {"hidden", o.hidden}, {"past", o.past}, {"future", o.future},
                      {"threads", threads}, {"frames", o.frames}, {"rounds", o.rounds}, {"avx512", kernels::avx512()},
                      {"samples", sampling ? o.samples : 0}, {"bf16", bf16}, {"load_average_before", load_before}};
  for (int n : kTrackCounts) {
    const Stream s = make_stream(n, warm + o.frames, o.future);
    json row;
    for (const auto& c : columns) {
      bar.set_status(fmt::format("{} tracks, {}", n, c.label));
      OnlineOptions opt;
      opt.width = 1280;
      opt.height = 640;
      opt.history = c.mode;
      opt.reencode_window = c.reencode;
      if (c.key.ends_with("_samples")) opt.samples = o.samples;
      opt.precision = c.precision;
      row[c.key + "_ms"] = frame_ms(model, opt, s, warm, o.rounds);
      bar.advance();
    }
    {
      bar.set_status(fmt::format("{} tracks, ConstAccel", n));
      OnlineOptions opt;
      opt.width = 1280;
      opt.height = 640;
      row["constaccel_ms"] = frame_ms(baseline, opt, s, warm, o.rounds);
      bar.advance();
    }
    {
      bar.set_status(fmt::format("{} windows, offline forward", n));
      auto b = random_windows(n, o.past, o.future, 1280, 640);
      torch::InferenceMode guard;
      model->set_precision(kernels::Precision::Fp32);
      double best = 1e30;
      for (int r = 0; r < o.rounds; ++r) {
        model->model()->forward(b);
        const auto start = Clock::now();
        for (int i = 0; i < o.frames; ++i) model->model()->forward(b);
        best = std::min(best, std::chrono::duration<double, std::milli>(Clock::now() - start).count() / o.frames);
      }
      row["offline_forward_ms"] = best;
      bar.advance();
    }
    result[fmt::format("{}_tracks", n)] = row;
  }
  std::string why = "--no-reference";
  if (o.reference) {
    bar.set_status("Python reference");
    // Its prediction timing uses the first 1, 10, 20 windows of its batch; few training repeats.
    const PeerRun peer{o.reference_script, threads, o.hidden, 20, o.past, o.future, std::max(3, o.frames / 3)};
    if (auto ref = run_reference_peer(peer, 1, why)) result["reference"] = *ref;
    bar.advance();
  }
  bar.finish();
  result["config"]["load_average_after"] = load_average();

  const bool have_ref = result.contains("reference");
  std::printf("\nms per frame (all live tracks of the frame in one batch)\n");
  std::printf("%-8s %10s %10s %15s %11s %12s %11s %15s %12s %16s\n", "tracks", "Streaming", "Window", "Window re-enc.",
              "Stream bf16", "Window bf16", "ConstAccel", "offline fwd", "Python ref", "Streaming vs ref");
  for (int n : kTrackCounts) {
    const json& r = result[fmt::format("{}_tracks", n)];
    std::string ref = "-", ratio = "-";
    const std::string key = fmt::format("predict_{}_vehicles_ms", n);
    if (have_ref && result["reference"].contains(key)) {
      const double v = result["reference"][key].get<double>();
      ref = fmt::format("{:.2f}", v);
      ratio = fmt::format("{:.2f}x faster", v / r["streaming_ms"].get<double>());
      result["streaming_vs_reference"][std::to_string(n)] = v / r["streaming_ms"].get<double>();
    }
    const auto ms = [&r](const char* key) { return r.contains(key) ? fmt::format("{:.2f}", r[key].get<double>()) : "-"; };
    std::printf("%-8d %10s %10s %15s %11s %12s %11.3f %15.2f %12s %16s\n", n, ms("streaming_ms").c_str(),
                ms("window_ms").c_str(), ms("window_reencode_ms").c_str(), ms("streaming_bf16_ms").c_str(),
                ms("window_bf16_ms").c_str(), r["constaccel_ms"].get<double>(), r["offline_forward_ms"].get<double>(),
                ref.c_str(), ratio.c_str());
  }
  if (sampling) {
    std::printf("\nms per frame with %d sampled futures per track beside the best guess\n", o.samples);
    std::printf("%-8s %22s %22s\n", "tracks", "Streaming", "Window");
    for (int n : kTrackCounts) {
      const json& r = result[fmt::format("{}_tracks", n)];
      std::printf("%-8d %22.2f %22.2f\n", n, r["streaming_samples_ms"].get<double>(), r["window_samples_ms"].get<double>());
    }
  }
  const json& r20 = result["20_tracks"];
  for (const auto& c : columns) {
    if (c.reencode) continue;
    const double mflop = 20 * rnn_ed_flop(config, c.mode == HistoryMode::Window ? config.past : 1) / 1e6;
    const double ms = r20[c.key + "_ms"].get<double>();
    std::printf("%s, 20 tracks: %.0f MFLOP per frame, %.1f GFLOP/s sustained\n", c.label.c_str(), mflop, mflop / ms);
  }
  if (!have_ref) std::printf("Python reference not run: %s\n", why.c_str());
  if (!o.json_path.empty()) {
    write_result_json(o.json_path, result);
    std::printf("wrote %s\n", o.json_path.c_str());
  }
}

// After `fvl bench` (order 90) has registered: a further subcommand of it.
RegisterCommand reg(91, [](CLI::App& app) {
  CLI::App* bench = bench_command(app);
  static OnlineBenchOptions o;
  auto* sub = bench->add_subcommand("online", "Online predictor: ms per frame with 1, 10, 20 live tracks (Streaming, Window), beside the Python reference");
  sub->add_option("--variant", o.variant, "Streaming model: " + model_names(streaming_models(), ", ") + " (the reference is xoe)")
      ->capture_default_str();
  sub->add_option("--hidden", o.hidden, "GRU hidden size")->check(CLI::PositiveNumber)->capture_default_str();
  add_horizon_options(sub, o.past, o.future);
  sub->add_option("--frames", o.frames, "Timed frames per figure")->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_option("--samples", o.samples, "Futures per track and frame a sampling model (cvae-*) draws beside its best guess (0: none)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--rounds", o.rounds, "Measurements per figure; the best is reported (the machine may be shared)")
      ->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_flag("!--no-reference", o.reference, "Skip the Python reference");
  sub->add_flag("!--no-bf16", o.bf16, "Skip the bf16 columns (there are none on a CPU without AVX512-BF16)");
  sub->add_option("--reference-script", o.reference_script, "The Python reference");
  sub->add_option("--json", o.json_path, "Also write the figures as JSON");
  sub->callback([] { run(o); });
});

}  // namespace
}  // namespace cmd_bench_online
}  // namespace fvl::cli

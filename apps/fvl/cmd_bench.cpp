// `fvl bench train|predict|all`: training samples/s and prediction latency of RNN-ED at the
// paper's shapes, fp32 and bf16, beside the Python reference (bench/reference_rnn_ed.py, installed
// in share/fvl/bench) run in the same invocation, as ratios, and against this CPU's arithmetic
// peaks measured in the same run. A benchmark, not a test: it prints figures.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <thread>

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
#include "fvl/kernels/gemm.hpp"
#include "fvl/models/registry.hpp"
#include "fvl/models/rnn_ed.hpp"
#include "fvl/models/workload.hpp"
#include "fvl/perception/detector.hpp"
#include "fvl/train/adam.hpp"

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

namespace fvl::cli {
namespace cmd_bench {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

struct BenchOptions {
  std::string variant = "xoe";
  int hidden = 512, batch = 64, past = 10, future = 10;
  int repeats = 10, rounds = 2;
  bool reference = true, cells = true, bf16 = true;
  std::string reference_script = (fvl::share_dir() / "bench" / "reference_rnn_ed.py").string();
  std::string json_path;
};

// Mean seconds per call over `repeats` calls after one warm-up call, as the reference measures.
template <class F>
double seconds(F&& f, int repeats) {
  f();
  const auto start = Clock::now();
  for (int i = 0; i < repeats; ++i) f();
  return std::chrono::duration<double>(Clock::now() - start).count() / repeats;
}

// The models the benchmark times: RNN-ED's variants, as the Python reference implements them.
std::vector<ModelName> rnn_ed_variants() {
  std::vector<ModelName> out;
  for (const ModelName& m : streaming_models())
    if (m.family->kind() == "rnn_ed") out.push_back(m);
  return out;
}

struct Measured {
  double train_step_ms = 0, train_samples_per_s = 0;
  std::vector<std::pair<int, double>> predict_ms, online_ms;
};

// One column: the fused kernels at `precision`, or (fused false) the plain libtorch modules.
Measured measure(const BenchOptions& o, bool fused, kernels::Precision precision, bool do_train, bool do_predict,
                 Progress& bar) {
  torch::manual_seed(0);
  auto config = ModelConfig::from_cli_name(o.variant, o.hidden, o.past, o.future);
  auto model = std::make_shared<RnnEd>(config);
  model->set_fused(fused);
  model->set_precision(precision);
  auto batch = random_windows(std::max(o.batch, 20), o.past, o.future);
  Measured m;
  if (do_train) {
    model->train();
    auto b = batch.slice(0, o.batch);
    auto target = target_offsets(b);
    // fvl train's step (train/trainer.hpp): the one-pass Adam, gradients cleared rather than zeroed.
    FusedAdam opt(model->parameters(), torch::optim::AdamOptions(5e-4));
    double best = 1e30;
    for (int r = 0; r < o.rounds; ++r) {
      best = std::min(best, seconds([&] {
        auto loss = torch::sqrt((model->forward(b) - target).pow(2).mean());
        clear_gradients(model->parameters());
        loss.backward();
        opt.step();
      }, o.repeats));
      bar.advance();
    }
    m.train_step_ms = best * 1e3;
    m.train_samples_per_s = o.batch / best;
  }
  if (do_predict) {
    model->eval();
    torch::InferenceMode guard;
    for (int n : {1, 10, 20}) {
      auto b = batch.slice(0, n);
      double best = 1e30, best_online = 1e30;
      // One frame of the online predictor: one encoder step per stream per track from kept
      // hidden states, then the decoder.
      auto in = model->normalised_inputs(b);
      auto hx = torch::zeros({n, o.hidden}), ho = torch::zeros({n, o.hidden});
      auto frame = [&] {
        hx = model->encode_step(RnnEd::Stream::X, hx, in.x.select(1, 0));
        torch::Tensor H;
        if (in.o.defined()) {
          ho = model->encode_step(RnnEd::Stream::O, ho, in.o.select(1, 0));
          H = model->fuse(hx, ho);
        } else {
          H = model->fuse(hx, {});
        }
        return model->decode(H, in.e);
      };
      for (int r = 0; r < o.rounds; ++r) {
        best = std::min(best, seconds([&] { model->forward(b); }, 3 * o.repeats));
        best_online = std::min(best_online, seconds(frame, 3 * o.repeats));
      }
      m.predict_ms.push_back({n, best * 1e3});
      m.online_ms.push_back({n, best_online * 1e3});
      bar.advance();
    }
  }
  return m;
}

json to_json(const Measured& m, bool train, bool predict) {
  json j;
  if (train) {
    j["train_step_ms"] = m.train_step_ms;
    j["train_samples_per_s"] = m.train_samples_per_s;
  }
  if (predict) {
    for (auto [n, ms] : m.predict_ms) j[fmt::format("predict_{}_vehicles_ms", n)] = ms;
    for (auto [n, ms] : m.online_ms) j[fmt::format("online_frame_{}_tracks_ms", n)] = ms;
  }
  return j;
}

std::string cell(const json& j, const std::string& key, const char* format = "{:.1f}") {
  if (!j.is_object() || !j.contains(key)) return "-";
  return fmt::format(fmt::runtime(format), j[key].get<double>());
}

void run_bench(const BenchOptions& o, bool train, bool predict) {
  const int threads = compute_threads();
  const auto config = ModelConfig::from_cli_name(o.variant, o.hidden, o.past, o.future);
  if (config.kind != "rnn_ed") throw InputError("--variant", "the benchmark times RNN-ED: " + model_names(rnn_ed_variants()));
  if (o.batch < 1) throw InputError("--batch", "must be positive");
  if (o.repeats < 1 || o.rounds < 1) throw InputError("--repeats", "repeats and rounds must be positive");
  const bool bf16 = o.bf16 && kernels::effective(kernels::Precision::Bf16) == kernels::Precision::Bf16;
  std::printf("fvl bench: %s, hidden %d, batch %d, %d past, %d future frames, %d threads, %s%s\n",
              config.display_name().c_str(), o.hidden, o.batch, o.past, o.future, threads,
              kernels::avx512() ? "AVX-512 kernels" : "BLAS kernels (no AVX-512)",
              bf16 ? ", AVX512-BF16" : o.bf16 ? " (no AVX512-BF16 here: no bf16 column)" : "");
  const double load_before = load_average();
  print_load(load_before);
  std::fflush(stdout);

  const int columns = 1 + (bf16 ? 1 : 0) + (o.cells ? 1 : 0);
  const int steps = 1 + columns * ((train ? o.rounds : 0) + (predict ? 3 : 0)) + (o.reference ? o.rounds : 0);
  Progress bar("bench", steps, "parts");
  bar.set_status("arithmetic peaks");
  const Peaks peaks = measure_peaks(threads);
  bar.advance();
  json result;
  result["config"] = {{"model", config.display_name()}, {"hidden", o.hidden}, {"batch", o.batch}, {"past", o.past},
                      {"future", o.future}, {"threads", threads}, {"repeats", o.repeats}, {"rounds", o.rounds},
                      {"avx512", kernels::avx512()}, {"bf16", bf16},
                      {"forward_mflop_per_sample", rnn_ed_flop(config, config.past) / 1e6},
                      {"load_average_before", load_before}};
  result["peak_gflop_per_s"] = peaks.to_json();
  bar.set_status("fvl fused fp32");
  result["fvl"] = to_json(measure(o, true, kernels::Precision::Fp32, train, predict, bar), train, predict);
  if (bf16) {
    bar.set_status("fvl fused bf16");
    result["fvl_bf16"] = to_json(measure(o, true, kernels::Precision::Bf16, train, predict, bar), train, predict);
  }
  if (o.cells) {
    bar.set_status("fvl libtorch cells");
    result["fvl_libtorch_cells"] =
        to_json(measure(o, false, kernels::Precision::Fp32, train, predict, bar), train, predict);
  }
  std::string why;
  if (o.reference) {
    bar.set_status("Python reference");
    const PeerRun peer{o.reference_script, threads, o.hidden, o.batch, o.past, o.future, o.repeats};
    if (auto ref = run_reference_peer(peer, o.rounds, why)) result["reference"] = *ref;
    bar.advance(o.rounds);
  } else {
    why = "--no-reference";
  }
  bar.finish();
  result["config"]["load_average_after"] = load_average();

  // Table: figure, fvl fp32, fvl bf16, fvl libtorch cells, reference, fp32 and bf16 against it.
  const json none;
  const json& f = result["fvl"];
  const json& h = result.contains("fvl_bf16") ? result["fvl_bf16"] : none;
  const json& c = result.contains("fvl_libtorch_cells") ? result["fvl_libtorch_cells"] : none;
  const json& r = result.contains("reference") ? result["reference"] : none;
  std::vector<std::tuple<std::string, std::string, bool>> rows;  // label, key, higher is better
  if (train) {
    rows.push_back({"train samples/s", "train_samples_per_s", true});
    rows.push_back({"train step ms", "train_step_ms", false});
  }
  if (predict) {
    for (int n : {1, 10, 20}) rows.push_back({fmt::format("predict {} vehicle{} ms", n, n > 1 ? "s" : ""), fmt::format("predict_{}_vehicles_ms", n), false});
    for (int n : {1, 10, 20}) rows.push_back({fmt::format("online frame {} track{} ms", n, n > 1 ? "s" : ""), fmt::format("online_frame_{}_tracks_ms", n), false});
  }
  std::printf("\n%-26s %11s %11s %13s %11s %12s %12s\n", "", "fvl fp32", "fvl bf16", "fvl GRUCell", "Python ref",
              "fp32 vs ref", "bf16 vs ref");
  json ratios;
  // How many times the reference's samples/s (higher is better), or how many times faster.
  const auto ratio = [&](const json& x, const std::string& key, bool higher, const char* name) {
    if (!r.contains(key) || !x.is_object() || !x.contains(key)) return std::string("-");
    const double v = higher ? x[key].get<double>() / r[key].get<double>() : r[key].get<double>() / x[key].get<double>();
    ratios[name][key] = v;
    return fmt::format("{:.2f}x", v);
  };
  for (auto& [label, key, higher] : rows) {
    const std::string a = ratio(f, key, higher, "fp32"), b = ratio(h, key, higher, "bf16");
    std::printf("%-26s %11s %11s %13s %11s %12s %12s\n", label.c_str(), cell(f, key).c_str(), cell(h, key).c_str(),
                cell(c, key).c_str(), cell(r, key).c_str(), a.c_str(), b.c_str());
  }
  if (!ratios.is_null()) result["vs_reference"] = ratios;
  std::printf("(vs ref: how many times the reference's samples/s, or how many times faster)\n\n");
  peaks.print(threads);
  if (train) {
    const double mflop = rnn_ed_flop(config, config.past) / 1e6;
    std::printf("training arithmetic: %.0f MFLOP forward per sample, x3 with backward:\n", mflop);
    for (auto [key, label, peak] : {std::tuple{"fvl", "fp32", peaks.fp32_all}, std::tuple{"fvl_bf16", "bf16", peaks.bf16_all}}) {
      if (!result.contains(key)) continue;
      const double gflops = 3 * mflop * result[key]["train_samples_per_s"].get<double>() / 1e3;
      result[key]["train_gflop_per_s"] = gflops;
      result[key]["train_share_of_peak"] = peak > 0 ? gflops / peak : 0.0;
      std::printf("  %s: %.0f GFLOP/s sustained, %.0f%% of the %s peak of %d threads measured above (%.0f GFLOP/s)\n",
                  label, gflops, peak > 0 ? 100 * gflops / peak : 0.0,
                  std::string(label) == "fp32" ? "fp32 FMA" : "bf16 vdpbf16ps", threads, peak);
    }
  }
  if (!r.is_object()) std::printf("Python reference not run: %s\n", why.c_str());
  if (!o.json_path.empty()) {
    write_result_json(o.json_path, result);
    std::printf("wrote %s\n", o.json_path.c_str());
  }
}

void add_options(CLI::App* sub, BenchOptions& o) {
  sub->add_option("--variant", o.variant, "RNN-ED variant: " + model_names(rnn_ed_variants(), ", ") + " (the reference is xoe)");
  sub->add_option("--hidden", o.hidden, "GRU hidden size")->check(CLI::PositiveNumber);
  sub->add_option("--batch", o.batch, "Training batch size")->check(CLI::PositiveNumber);
  add_horizon_options(sub, o.past, o.future);
  sub->add_option("--repeats", o.repeats, "Timed calls per measurement (mean, after one warm-up)")->check(CLI::PositiveNumber);
  sub->add_option("--rounds", o.rounds, "Measurements per figure; the best is reported (the machine may be shared)")->check(CLI::PositiveNumber);
  sub->add_flag("!--no-reference", o.reference, "Skip the Python reference");
  sub->add_flag("!--no-cells", o.cells, "Skip the plain libtorch GRUCell path");
  sub->add_flag("!--no-bf16", o.bf16, "Skip the bf16 column (there is none on a CPU without AVX512-BF16)");
  sub->add_option("--reference-script", o.reference_script, "The Python reference");
  sub->add_option("--json", o.json_path, "Also write the figures as JSON");
}

// `fvl bench detector`: the detector's ms per frame (letterbox, forward, decoding and NMS; the
// image already decoded) on a real KITTI frame, at each OpenCV thread count asked for.
struct DetectorBenchOptions {
  std::string model;
  std::string frame;  ///< empty: kKittiFrame of the data folder
  std::vector<int> threads{1, 2};
  int frames = 20, rounds = 2;
  std::string json_path;
};

constexpr const char* kKittiFrame = "kitti-raw/residential-268/image_02/000000.jpg";

void run_detector_bench(const DetectorBenchOptions& o) {
  std::error_code ec;
  const std::string frame = o.frame.empty() ? (data_dir() / kKittiFrame).string() : o.frame;
  if (o.frame.empty() && (data_dir().empty() || !fs::exists(frame, ec))) {
    std::printf("fvl bench detector: skipped: %s; or give --frame FILE\n", missing_data_hint(kKittiFrame).c_str());
    return;
  }
  const cv::Mat image = cv::imread(frame, cv::IMREAD_COLOR);
  if (image.empty()) throw InputError(frame, "cannot read the image");
  perception::DetectorOptions options;
  options.model = perception::resolve_detector_model(o.model);
  perception::Detector detector(options);
  const auto& r = detector.options();
  std::printf("fvl bench detector: %s (%s at %d x %d) on %s (%d x %d); %d timed frames per figure, best of %d\n",
              r.model.c_str(), perception::to_string(r.layout).c_str(), r.input_size, r.input_size, frame.c_str(),
              image.cols, image.rows, o.frames, o.rounds);
  const int cv_threads = cv::getNumThreads();
  json result = {{"model", r.model.string()}, {"frame", frame}, {"input_size", r.input_size}};
  std::size_t boxes = 0;
  for (int t : o.threads) {
    cv::setNumThreads(t);
    double best = 1e30;
    for (int round = 0; round < o.rounds; ++round)
      best = std::min(best, seconds([&] { boxes = detector.detect(image, 0).size(); }, o.frames));
    std::printf("  %d thread%s: %7.1f ms a frame (%5.1f frames/s), %zu vehicles\n", t, t == 1 ? " " : "s", 1000 * best,
                1 / best, boxes);
    result["ms_per_frame"][std::to_string(t)] = 1000 * best;
  }
  cv::setNumThreads(cv_threads);
  if (!o.json_path.empty()) {
    write_result_json(o.json_path, result);
    std::printf("wrote %s\n", o.json_path.c_str());
  }
}

RegisterCommand reg(90, [](CLI::App& app) {
  auto* bench = app.add_subcommand("bench", "Speed of training and prediction beside the Python reference");
  bench->require_subcommand(1);
  static BenchOptions o;
  struct Sub {
    const char* name;
    const char* help;
    bool train, predict;
  };
  for (const Sub& s : {Sub{"train", "Training samples/s (hidden 512, batch 64, 10 + 10 frames, XOE)", true, false},
                       Sub{"predict", "Prediction latency for 1, 10 and 20 vehicles", false, true},
                       Sub{"all", "Both", true, true}}) {
    auto* sub = bench->add_subcommand(s.name, s.help);
    add_options(sub, o);
    sub->callback([s] { run_bench(o, s.train, s.predict); });
  }
  static DetectorBenchOptions d;
  auto* sub = bench->add_subcommand("detector", "Detector ms per frame on a real KITTI frame at 1 and 2 threads");
  sub->add_option("--model", d.model, "ONNX model (default: the shipped YOLOX-Nano)");
  sub->add_option("--frame", d.frame, std::string("Image to detect on (default: ") + kKittiFrame + " of the data folder)");
  sub->add_option("--threads-list", d.threads, "OpenCV thread counts to time")->delimiter(',')->capture_default_str();
  sub->add_option("--frames", d.frames, "Timed frames per figure (mean, after one warm-up)")
      ->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_option("--rounds", d.rounds, "Measurements per figure; the best is reported (the machine may be shared)")
      ->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_option("--json", d.json_path, "Also write the figures as JSON");
  sub->callback([] { run_detector_bench(d); });
});

}  // namespace
}  // namespace cmd_bench
}  // namespace fvl::cli

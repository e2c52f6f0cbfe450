// `fvl bench distributed`: training samples/s of data-parallel RNN-ED on this machine for world
// size 1 and 2 (one thread per rank, ranks over loopback through c10d/Gloo as torchrun starts
// them), and the time of the gradient all-reduce per step: what adding a rank gains and costs.
// Each figure comes from fresh processes of this binary (`--worker`), so both world sizes run
// alike; the ranks are started with RANK/WORLD_SIZE/MASTER_ADDR/MASTER_PORT set.
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdio>
#include <future>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/text.hpp"
#include "fvl/core/version.hpp"
#include "fvl/models/model.hpp"
#include "fvl/models/registry.hpp"
#include "fvl/models/workload.hpp"
#include "fvl/train/distributed.hpp"
#include "fvl/train/trainer.hpp"
#include "options.hpp"

namespace fvl::cli {
namespace cmd_bench_distributed {
namespace {

using nlohmann::json;

struct DistBenchOptions {
  std::string variant = "xoe";
  int hidden = 128, batch = 64, past = 10, future = 10;
  int windows = 2048, epochs = 2;  // the first epoch warms up; the last is timed
  std::string world_sizes = "1,2";
  std::string json_path;
  bool worker = false;
};

// One rank (or the single process): trains `epochs` epochs, times the last; rank 0 prints a JSON line.
void worker(const DistBenchOptions& o) {
  const DistributedEnv env = distributed_env_from_environment();
  std::shared_ptr<Collective> comm;
  if (env.distributed()) comm = connect_process_group(env, std::chrono::seconds(120));
  set_progress_sink(nullptr);
  const ModelConfig cfg = ModelConfig::from_cli_name(o.variant, o.hidden, o.past, o.future);
  torch::manual_seed(2);
  TrainOptions t;
  t.epochs = o.epochs;
  t.batch = o.batch;
  torch::manual_seed(1);  // every rank the same windows
  Trainer trainer(make_model(cfg), t, random_windows(o.windows, o.past, o.future, 1280, 640), WindowBatch{});
  trainer.distribute(comm);
  double seconds = 0, reduce = 0;
  std::int64_t steps = 0;
  for (int e = 0; e < o.epochs; ++e) {
    const double r0 = trainer.all_reduce_seconds();
    const std::int64_t s0 = trainer.all_reduce_steps();
    seconds = trainer.run_epoch().seconds;
    reduce = trainer.all_reduce_seconds() - r0;
    steps = trainer.all_reduce_steps() - s0;
  }
  if (env.rank != 0) return;
  json j{{"world_size", env.world_size},       {"samples_per_second", o.windows / seconds},
         {"epoch_seconds", seconds},           {"steps", steps},
         {"all_reduce_ms_per_step", steps ? 1000 * reduce / steps : 0.0},
         {"buckets", trainer.gradient_buckets()}, {"gradient_mb", trainer.gradient_bytes() / 1e6}};
  std::printf("RESULT %s\n", j.dump().c_str());
}

int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  if (s < 0 || ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len) != 0)
    throw std::runtime_error("bench distributed: no free local port");
  ::close(s);
  return ntohs(a.sin_port);
}

std::string run_capture(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) throw std::runtime_error("bench distributed: cannot start " + cmd);
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  if (::pclose(p) != 0) throw std::runtime_error("bench distributed: a rank failed:\n" + out);
  return out;
}

json measure(const DistBenchOptions& o, int world) {
  const std::string self = fvl::program_path().string();
  const std::string args = fmt::format(
      "--quiet --threads 1 bench distributed --worker --variant {} --hidden {} --batch {} --windows {} --epochs {}",
      o.variant, o.hidden, o.batch, o.windows, o.epochs);
  const int port = free_port();
  std::vector<std::future<std::string>> ranks;
  for (int r = 0; r < world; ++r)
    ranks.push_back(std::async(std::launch::async, [&, r] {
      return run_capture(fmt::format("env -u TORCHELASTIC_USE_AGENT_STORE RANK={0} LOCAL_RANK={0} WORLD_SIZE={1} "
                                     "MASTER_ADDR=127.0.0.1 MASTER_PORT={2} '{3}' {4}",
                                     r, world, port, self, args));
    }));
  std::string out0;
  for (int r = 0; r < world; ++r) {
    const std::string out = ranks[static_cast<std::size_t>(r)].get();
    if (r == 0) out0 = out;
  }
  const auto at = out0.find("RESULT ");
  if (at == std::string::npos) throw std::runtime_error("bench distributed: rank 0 gave no result:\n" + out0);
  return json::parse(out0.substr(at + 7, out0.find('\n', at) - at - 7));
}

void run(const DistBenchOptions& o) {
  if (o.worker) return worker(o);
  std::vector<int> worlds;
  for (const auto& w : split_list(o.world_sizes)) {
    worlds.push_back(parse_integer(w, "--world-sizes", "a world size"));
    if (worlds.back() < 1) throw InputError("--world-sizes", fmt::format("a world size must be at least 1, got {}", w));
  }
  std::printf("data-parallel training, RNN-ED-%s hidden %d, batch %d per rank, %d synthetic windows, 1 thread per "
              "rank, ranks over loopback (c10d Gloo); epoch %d of %d timed\n",
              o.variant.c_str(), o.hidden, o.batch, o.windows, o.epochs, o.epochs);
  std::printf("%-10s %12s %10s %22s %8s\n", "world size", "samples/s", "steps", "all-reduce ms/step", "buckets");
  json results = json::array();
  for (int w : worlds) {
    const json r = measure(o, w);
    std::printf("%-10d %12.0f %10lld %22.2f %8d\n", w, r["samples_per_second"].get<double>(),
                static_cast<long long>(r["steps"].get<std::int64_t>()), r["all_reduce_ms_per_step"].get<double>(),
                r["buckets"].get<int>());
    std::fflush(stdout);
    results.push_back(r);
  }
  if (results.size() >= 2)
    std::printf("speed-up of world size %d over %d: %.2fx (ideal %.0fx; the cores are shared with whatever else runs)\n",
                results.back()["world_size"].get<int>(), results.front()["world_size"].get<int>(),
                results.back()["samples_per_second"].get<double>() / results.front()["samples_per_second"].get<double>(),
                results.back()["world_size"].get<double>() / results.front()["world_size"].get<double>());
  if (!o.json_path.empty()) {
    write_result_json(o.json_path, json{{"benchmark", "distributed"}, {"results", results}});
    std::printf("wrote %s\n", o.json_path.c_str());
  }
}

// After `fvl bench` (order 90) has registered: a further subcommand of it.
RegisterCommand reg(92, [](CLI::App& app) {
  CLI::App* bench = bench_command(app);
  static DistBenchOptions o;
  auto* sub = bench->add_subcommand(
      "distributed", "Data-parallel training (torch.distributed, Gloo): samples/s for world size 1 and 2, 1 thread per "
                     "rank, and the gradient all-reduce ms per step");
  sub->add_option("--variant", o.variant, "Learned model: " + model_name_list({ModelRole::Learned}, ", "))->capture_default_str();
  sub->add_option("--hidden", o.hidden, "GRU hidden size")->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_option("--batch", o.batch, "Batch per rank")->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_option("--windows", o.windows, "Training windows per epoch (all ranks together)")
      ->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_option("--epochs", o.epochs, "Epochs; the last is timed")->check(CLI::Range(2, 100))->capture_default_str();
  sub->add_option("--world-sizes", o.world_sizes, "World sizes to measure, comma separated")->capture_default_str();
  sub->add_option("--json", o.json_path, "Also write the figures as JSON");
  sub->add_flag("--worker", o.worker, "(internal) run as one rank of a measurement")->group("");
  sub->callback([] { run(o); });
});

}  // namespace
}  // namespace cmd_bench_distributed
}  // namespace fvl::cli

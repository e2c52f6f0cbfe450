// Data-parallel training over torch.distributed (c10d, Gloo) with 2 processes over loopback,
// started with torchrun's variables (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT), and
// by the real launchers: Open MPI's mpirun and PyTorch's torchrun (with the flags that work on
// Debian 12's Python 3.11):
//   - 2 ranks with --batch B follow 1 process with --batch 2B on the same data order: the models
//     after the same steps agree to float summation order (RNN-ED-XOE, all three streams; the
//     Euclidean and the RMSE loss, a last step split unevenly over the ranks);
//   - a rank that does not come, fails or is killed ends the other with an error naming it, not a
//     hang.
// Conv1D is not in the equality test: its batch norm normalises with each rank's own batch
// statistics (train/trainer.hpp), so 2 x B is not 2B for it, as in DistributedDataParallel
// without SyncBatchNorm.
#include <gtest/gtest.h>

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <future>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/models/checkpoint_file.hpp"
#include "support/test_support.hpp"

namespace fs = std::filesystem;
using namespace fvl;

namespace {

int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(s);
  return ntohs(a.sin_port);
}

/// The launcher's environment for `rank` of 2, then fvl with one thread; a hang fails (timeout).
std::string rank_command(int rank, int port, const std::string& args) {
  return fmt::format(
      "env -u TORCHELASTIC_USE_AGENT_STORE RANK={0} WORLD_SIZE=2 LOCAL_RANK={0} MASTER_ADDR=127.0.0.1 "
      "MASTER_PORT={1} timeout 600 '{2}' --quiet --threads 1 {3}",
      rank, port, test::cli_path().string(), args);
}

/// Whether a launcher program is installed (scripts/install-deps.sh installs both).
bool have(const std::string& program) { return test::run_shell("command -v " + program + " >/dev/null").exit_code == 0; }

/// Runs the two ranks' commands at once.
std::pair<test::CommandResult, test::CommandResult> run_two(const std::string& rank0, const std::string& rank1) {
  auto a = std::async(std::launch::async, [&] { return test::run_shell(rank0); });
  auto b = std::async(std::launch::async, [&] { return test::run_shell(rank1); });
  return {a.get(), b.get()};
}

/// The largest difference of the two checkpoints' parameters, and the largest parameter.
std::pair<double, double> parameter_distance(const fs::path& a, const fs::path& b) {
  const auto ma = load_model(a), mb = load_model(b);
  const auto pa = ma->named_parameters(), pb = mb->named_parameters();
  EXPECT_EQ(pa.size(), pb.size());
  double diff = 0, scale = 0;
  for (const auto& item : pa) {
    const torch::Tensor& x = item.value();
    const torch::Tensor& y = pb[item.key()];
    diff = std::max(diff, (x - y).abs().max().item<double>());
    scale = std::max(scale, x.abs().max().item<double>());
  }
  return {diff, scale};
}

class Distributed : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("fvl-dist");
    // True features of a few unrendered videos: boxes, flow and ego-motion for RNN-ED-XOE.
    const auto r = test::run_cli(fmt::format(
        "--threads 1 simulate --out '{}' --videos 6 --min-seconds 4 --max-seconds 5 --seed 3 --no-render --no-stats "
        "--train-fraction 1 --jobs 1",
        (dir_->path() / "sim").string()));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path path(const std::string& name) { return dir_->path() / name; }
  /// 133 training windows (of 134): each of the 2 epochs is 9 steps of 16 windows (2 x 8, or 1 x 16),
  /// the last of 5, which the ranks split 3 + 2.
  static std::string train_args(const std::string& out, int batch, const std::string& extra = "") {
    return fmt::format(
        "train --data '{}' --model xoe --hidden 16 --epochs 2 --batch {} --max-windows 133 --val-fraction 0.2 "
        "--stride 2 --seed 5 --dist-timeout 60 --out '{}' {}",
        (dir_->path() / "sim/store").string(), batch, out, extra);
  }
  static test::TempDir* dir_;
};
test::TempDir* Distributed::dir_ = nullptr;

}  // namespace

TEST_F(Distributed, TwoRanksOfBatchBFollowOneProcessOfBatch2B) {
  for (const std::string loss : {"euclidean", "rmse"}) {
    SCOPED_TRACE(loss);
    const std::string opt = "--loss " + loss;
    const int port = free_port();
    const auto [r0, r1] = run_two(rank_command(0, port, train_args(path("two-" + loss).string(), 8, opt)),
                                  rank_command(1, port, train_args(path("two-" + loss).string(), 8, opt)));
    ASSERT_EQ(r0.exit_code, 0) << r0.output << "\n--- rank 1:\n" << r1.output;
    ASSERT_EQ(r1.exit_code, 0) << r1.output;
    EXPECT_NE(r0.output.find("data-parallel: 2 ranks"), std::string::npos) << r0.output;
    EXPECT_NE(r0.output.find("train:      133 windows"), std::string::npos) << r0.output;
    // 133 windows in steps of 16: 8 an epoch, the last 5 joining the eighth (trainer.hpp: mini_batches).
    EXPECT_NE(r0.output.find("all-reduce of the gradients: 16 steps"), std::string::npos) << r0.output;
    EXPECT_EQ(r1.output.find("data-parallel"), std::string::npos) << r1.output;  // only rank 0 talks

    auto one = test::run_cli(fmt::format("--threads 1 {}", train_args(path("one-" + loss).string(), 16, opt)));
    ASSERT_EQ(one.exit_code, 0) << one.output;
    // Another data order (batch 8 in one process): how far apart different runs end.
    auto other = test::run_cli(fmt::format("--threads 1 {}", train_args(path("other-" + loss).string(), 8, opt)));
    ASSERT_EQ(other.exit_code, 0) << other.output;

    const auto [diff, scale] = parameter_distance(path("two-" + loss) / "last.pt", path("one-" + loss) / "last.pt");
    const auto [control, unused] = parameter_distance(path("one-" + loss) / "last.pt", path("other-" + loss) / "last.pt");
    EXPECT_GT(scale, 0.05);
    EXPECT_LT(diff, 2e-5 * std::max(1.0, scale)) << "2 ranks x 8 vs 1 x 16";
    EXPECT_GT(control, 100 * diff) << "batch 8 vs 16 should be far apart";
    // Rank 0 wrote the run, as one process does.
    for (const char* f : {"config.json", "best.pt", "loss.csv"}) EXPECT_TRUE(fs::exists(path("two-" + loss) / f)) << f;
  }
}

TEST_F(Distributed, ResumeRestoresEveryRank) {
  // 1 epoch, then resumed to 2, against 2 epochs in one go: the same model (every rank reloads
  // rank 0's last.pt, and the replicas go on together).
  const std::string out = path("resumed").string();
  int port = free_port();
  std::string args = train_args(out, 8);
  args.replace(args.find("--epochs 2"), 10, "--epochs 1");
  auto [a0, a1] = run_two(rank_command(0, port, args), rank_command(1, port, args));
  ASSERT_EQ(a0.exit_code, 0) << a0.output;
  ASSERT_EQ(a1.exit_code, 0) << a1.output;
  port = free_port();
  const std::string resume = fmt::format("train --resume --epochs 2 --dist-timeout 60 --out '{}'", out);
  auto [b0, b1] = run_two(rank_command(0, port, resume), rank_command(1, port, resume));
  ASSERT_EQ(b0.exit_code, 0) << b0.output;
  ASSERT_EQ(b1.exit_code, 0) << b1.output;
  EXPECT_NE(b0.output.find("resumed after epoch 1"), std::string::npos) << b0.output;
  if (!fs::exists(path("two-euclidean") / "last.pt")) GTEST_SKIP() << "needs TwoRanksOfBatchBFollowOneProcessOfBatch2B";
  const auto [diff, scale] = parameter_distance(fs::path(out) / "last.pt", path("two-euclidean") / "last.pt");
  EXPECT_LT(diff, 2e-5 * std::max(1.0, scale));
}

TEST_F(Distributed, AMissingRankTimesOutNamingIt) {
  const auto start = std::chrono::steady_clock::now();
  std::string args = train_args(path("alone").string(), 8);
  args.replace(args.find("--dist-timeout 60"), 17, "--dist-timeout 3");
  const auto r = test::run_shell(rank_command(0, free_port(), args));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("rank 1 of 2 did not join"), std::string::npos) << r.output;
  EXPECT_LT(seconds, 60) << r.output;
}

TEST_F(Distributed, AFailingOrKilledRankEndsTheOtherNamingIt) {
  {
    // Rank 1 cannot read its data: it says why, and rank 0 names it and quotes it.
    const int port = free_port();
    std::string bad = train_args(path("failing").string(), 8);
    bad.replace(bad.find("sim/store"), 9, "no/such/store");
    const auto [r0, r1] = run_two(rank_command(0, port, train_args(path("failing").string(), 8)), rank_command(1, port, bad));
    EXPECT_NE(r1.exit_code, 0);
    EXPECT_NE(r1.output.find("no/such/store"), std::string::npos) << r1.output;
    EXPECT_NE(r0.exit_code, 0) << r0.output;
    EXPECT_NE(r0.output.find("rank 1 failed"), std::string::npos) << r0.output;
    EXPECT_NE(r0.output.find("no/such/store"), std::string::npos) << r0.output;
  }
  {
    // Rank 1 is killed while the job runs (or before it joins): rank 0 stops within its timeout.
    const int port = free_port();
    std::string args = train_args(path("killed").string(), 8);
    // Far more epochs than 8 s can do (one of these is ~10 ms): rank 1 is killed mid-run.
    args.replace(args.find("--epochs 2"), 10, "--epochs 100000");
    args.replace(args.find("--dist-timeout 60"), 17, "--dist-timeout 20");
    const auto start = std::chrono::steady_clock::now();
    // timeout(1) runs fvl as its child: kill that child, the rank itself.
    const std::string killer = rank_command(1, port, args) + " & pid=$!; sleep 8; pkill -9 -P $pid; wait $pid";
    const auto [r0, r1] = run_two(rank_command(0, port, args), killer);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_NE(r0.exit_code, 0) << r0.output;
    EXPECT_NE(r0.output.find("rank 1"), std::string::npos) << r0.output;
    EXPECT_EQ(r0.output.find("rank 0 died"), std::string::npos) << r0.output;
    EXPECT_LT(seconds, 120) << r0.output;
  }
}

// The launchers users have, as programs, not variables set by hand: each starts 2 ranks that
// train as the 2 ranks above do (the model of 1 process with twice the batch).
class Launchers : public Distributed {
 protected:
  /// One process with batch 16: what 2 ranks of batch 8 must end at.
  static fs::path one_process() {
    const fs::path out = path("one-euclidean");
    if (!fs::exists(out / "last.pt")) {
      const auto r = test::run_cli(fmt::format("--threads 1 {}", train_args(out.string(), 16, "--loss euclidean")));
      EXPECT_EQ(r.exit_code, 0) << r.output;
    }
    return out / "last.pt";
  }
  /// Runs `launch` (a launcher's command line that starts `fvl`, followed by fvl's training
  /// arguments) and checks that `launcher`'s 2 ranks trained as 1 process with twice the batch,
  /// and that the output says `also`.
  static void expect_two_ranks(const std::string& launch, const std::string& launcher, const std::string& also,
                               const fs::path& run) {
    const auto r = test::run_shell(fmt::format("{} '{}' --quiet --threads 1 {} --loss euclidean", launch,
                                               test::cli_path().string(), train_args(run.string(), 8)));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find("data-parallel: 2 ranks (started by " + launcher + "; Gloo, rendezvous "), std::string::npos)
        << r.output;
    EXPECT_NE(r.output.find(also), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("train:      133 windows"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("all-reduce of the gradients: 16 steps"), std::string::npos) << r.output;  // 8 an epoch
    const auto [diff, scale] = parameter_distance(run / "last.pt", one_process());
    EXPECT_GT(scale, 0.05);
    EXPECT_LT(diff, 2e-5 * std::max(1.0, scale)) << "2 ranks x 8 vs 1 x 16";
  }
};

TEST_F(Launchers, MpirunStartsTwoRanks) {
  if (!have("mpirun")) GTEST_SKIP() << "no mpirun (Debian's openmpi-bin; scripts/install-deps.sh installs it)";
  // mpirun gives the ranks (OMPI_COMM_WORLD_*) and no rendezvous host: all ranks run here, so fvl
  // meets on 127.0.0.1. Only the port is given, as for two jobs on one machine. As root (CI)
  // Open MPI wants --allow-run-as-root; --oversubscribe lets 2 ranks share fewer cores.
  expect_two_ranks(fmt::format("env -u RANK -u WORLD_SIZE -u MASTER_ADDR MASTER_PORT={} timeout 600 mpirun -np 2 "
                               "--oversubscribe --allow-run-as-root -x MASTER_PORT",
                               free_port()),
                   "Open MPI", "rendezvous 127.0.0.1:", path("mpirun"));
}

TEST_F(Launchers, TorchrunStartsTwoRanks) {
  if (!have("torchrun")) GTEST_SKIP() << "no torchrun (Debian's python3-torch; scripts/install-deps.sh installs it)";
  // torch 1.13's torchrun on Python 3.11 fails on the default --redirects/--tee of 0 (its Std enum
  // no longer lists 0 when iterated); 1 (stdout) for both works. torchrun's agent hosts the store.
  expect_two_ranks(fmt::format("env -u RANK -u WORLD_SIZE timeout 600 torchrun --nproc_per_node 2 --master_port {} "
                               "--redirects 1 --tee 1 --log_dir '{}' --no_python",
                               free_port(), path("torchrun-logs").string()),
                   "torchrun", "torchrun's store", path("torchrun"));
}

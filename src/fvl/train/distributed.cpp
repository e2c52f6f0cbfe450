#include "fvl/train/distributed.hpp"

#include <cstdlib>
#include <optional>
#include <thread>

#include <fmt/format.h>
// Debian's libtorch_cpu.so is built with c10d and Gloo (it exports c10d::ProcessGroupGloo and
// c10d::TCPStore); its CMake target defines USE_C10D_GLOO, which guards the header, and the
// header includes Gloo's (libgloo-dev).
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/launcher.hpp"

#ifndef USE_C10D_GLOO
#error "libtorch without c10d Gloo: fvl's distributed training needs USE_C10D_GLOO (torch_cpu's CMake target)"
#endif

namespace fvl {

namespace {
std::string ranks_text(const std::vector<int>& ranks) {
  return fmt::format("{} {}", ranks.size() == 1 ? "rank" : "ranks", fmt::join(ranks, ", "));
}
}  // namespace

DistributedEnv distributed_env_from_environment() {
  DistributedEnv e;
  const auto launch = launch_rank_from_environment();
  if (!launch || launch->world_size == 1) return e;
  if (launch->world_size == 0)
    throw InputError(launch->size_variable, fmt::format("is not set, but {} is: the number of ranks", launch->rank_variable));
  e.rank = launch->rank;
  e.world_size = launch->world_size;
  e.local_rank = launch->local_rank;
  e.launcher = launch->launcher;
  if (const auto addr = env_value("MASTER_ADDR")) {
    e.master_addr = *addr;
  } else if (!launch->first_host.empty()) {
    e.master_addr = launch->first_host;  // srun: rank 0 runs on the step's first node
  } else if (launch->single_machine) {
    e.master_addr = "127.0.0.1";
  } else {
    throw InputError("MASTER_ADDR", fmt::format("not set, and {} (ranks on several machines) does not say where rank 0 "
                                                "runs: export MASTER_ADDR=<rank 0's host> to every rank{}",
                                                launch->launcher,
                                                launch->launcher == "Open MPI" ? " (mpirun -x MASTER_ADDR=HOST)" : ""));
  }
  e.master_port = env_integer("MASTER_PORT", 1, 65535).value_or(kDefaultMasterPort);
  e.agent_store = env_value("TORCHELASTIC_USE_AGENT_STORE").value_or("") == "True";
  e.attempt = env_value("TORCHELASTIC_RESTART_COUNT").value_or("0");
  return e;
}

namespace {

constexpr auto kRollCallWait = std::chrono::seconds(5);

class GlooCollective final : public Collective {
 public:
  GlooCollective(const DistributedEnv& env, std::chrono::milliseconds timeout) : env_(env), timeout_(timeout) {
    const std::string where = fmt::format("rank {} of {}", env.rank, env.world_size);
    try {
      c10d::TCPStoreOptions o;
      o.port = static_cast<std::uint16_t>(env.master_port);
      o.isServer = !env.agent_store && env.rank == 0;
      o.numWorkers = env.world_size;
      o.waitWorkers = false;  // the join below says who is missing
      o.timeout = timeout;
      auto tcp = c10::make_intrusive<c10d::TCPStore>(env.master_addr, o);
      store_ = env.agent_store ? c10::intrusive_ptr<c10d::Store>(
                                     c10::make_intrusive<c10d::PrefixStore>("/worker/attempt_" + env.attempt, tcp))
                               : c10::intrusive_ptr<c10d::Store>(tcp);
    } catch (const std::exception& e) {
      throw DistributedError(fmt::format("{}: cannot reach the rendezvous store at {}:{} within {} s ({}){}", where,
                                         env.master_addr, env.master_port, timeout.count() / 1000, first_line(e),
                                         env.rank == 0 ? "" : "; is rank 0 running, and MASTER_ADDR its host?"));
    }
    join(where);
    try {
      auto options = c10d::ProcessGroupGloo::Options::create(timeout);
      if (const char* ifname = std::getenv("GLOO_SOCKET_IFNAME"); ifname && *ifname)
        options->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(ifname));
      else
        options->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
      options->threads = 2;
      pg_ = c10::make_intrusive<c10d::ProcessGroupGloo>(c10::make_intrusive<c10d::PrefixStore>("fvl/gloo", store_),
                                                        env.rank, env.world_size, options);
    } catch (const std::exception& e) {
      throw DistributedError(
          fmt::format("{}: Gloo could not connect the ranks ({}): {}", where, first_line(e), roll_call("connect")));
    }
  }

  int rank() const override { return env_.rank; }
  int world_size() const override { return env_.world_size; }

  void all_reduce_sum(std::vector<torch::Tensor>& tensors, const std::string& what) override {
    std::vector<c10::intrusive_ptr<c10d::Work>> works;
    guarded(what, [&] {
      for (torch::Tensor& t : tensors) {
        std::vector<at::Tensor> one{t};
        works.push_back(pg_->allreduce(one, c10d::AllreduceOptions{}));
      }
      for (auto& w : works) w->wait(timeout_);
    });
  }

  void broadcast(std::vector<torch::Tensor>& tensors, int root, const std::string& what) override {
    guarded(what, [&] {
      for (torch::Tensor& t : tensors) {
        std::vector<at::Tensor> one{t};
        c10d::BroadcastOptions o;
        o.rootRank = root;
        pg_->broadcast(one, o)->wait(timeout_);
      }
    });
  }

  void barrier(const std::string& what) override {
    guarded(what, [&] { pg_->barrier()->wait(timeout_); });
  }

  void report_failure(const std::string& message) noexcept override {
    try {
      const std::string text = message.substr(0, 2000);
      store_->set(fmt::format("fvl/error/{}", env_.rank), std::vector<std::uint8_t>(text.begin(), text.end()));
    } catch (...) {
    }
  }

 private:
  static std::string first_line(const std::exception& e) {
    std::string s = e.what();
    // c10::Error appends a C++ backtrace after the message.
    if (const auto nl = s.find('\n'); nl != std::string::npos) s.resize(nl);
    return s;
  }

  template <class F>
  void guarded(const std::string& what, F&& f) {
    try {
      f();
    } catch (const DistributedError&) {
      throw;
    } catch (const std::exception& e) {
      throw DistributedError(fmt::format("rank {} of {}: {} failed or timed out after {} s ({}): {}", env_.rank,
                                         env_.world_size, what, timeout_.count() / 1000, first_line(e),
                                         roll_call(what)));
    }
  }

  // Every rank announces itself; those that do not within the timeout are named.
  void join(const std::string& where) {
    try {
      store_->set(fmt::format("fvl/join/{}", env_.rank), std::vector<std::uint8_t>{1});
      const auto deadline = std::chrono::steady_clock::now() + timeout_;
      for (;;) {
        std::vector<int> missing;
        for (int r = 0; r < env_.world_size; ++r)
          if (!store_->check({fmt::format("fvl/join/{}", r)})) missing.push_back(r);
        if (missing.empty()) return;
        if (std::chrono::steady_clock::now() > deadline)
          throw DistributedError(fmt::format("{}: the rendezvous at {}:{} timed out after {} s: {} of {} did not join",
                                             where, env_.master_addr, env_.master_port, timeout_.count() / 1000,
                                             ranks_text(missing), env_.world_size));
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    } catch (const DistributedError&) {
      throw;
    } catch (const std::exception& e) {
      throw DistributedError(fmt::format("{}: the rendezvous store failed ({})", where, first_line(e)));
    }
  }

  // Which ranks are gone: the survivors of a failed collective answer in the store; a rank that
  // reported its own error is quoted.
  std::string roll_call(const std::string& what) noexcept {
    try {
      const int call = ++roll_calls_;
      store_->set(fmt::format("fvl/alive/{}/{}/{}", what, call, env_.rank), std::vector<std::uint8_t>{1});
      std::vector<int> silent;
      const auto deadline = std::chrono::steady_clock::now() + std::min<std::chrono::milliseconds>(timeout_, kRollCallWait);
      do {
        silent.clear();
        for (int r = 0; r < env_.world_size; ++r)
          if (!store_->check({fmt::format("fvl/alive/{}/{}/{}", what, call, r)})) silent.push_back(r);
        if (silent.empty()) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      } while (std::chrono::steady_clock::now() < deadline);
      std::string out;
      for (int r = 0; r < env_.world_size; ++r) {
        if (!store_->check({fmt::format("fvl/error/{}", r)})) continue;
        const auto bytes = store_->get(fmt::format("fvl/error/{}", r));
        out += fmt::format("rank {} failed: {}; ", r, std::string(bytes.begin(), bytes.end()));
      }
      if (!silent.empty())
        out += fmt::format("{} died or stopped responding (no answer in the store)", ranks_text(silent));
      else if (out.empty())
        out = "every rank is still alive (a network failure?)";
      return out;
    } catch (const std::exception&) {
      // The store is gone with the process that hosted it.
      return env_.agent_store ? "the rendezvous store (torchrun's agent) is gone"
                              : "rank 0 died or stopped responding (it hosted the rendezvous store, which is gone)";
    }
  }

  DistributedEnv env_;
  std::chrono::milliseconds timeout_;
  c10::intrusive_ptr<c10d::Store> store_;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> pg_;
  int roll_calls_ = 0;
};

}  // namespace

std::shared_ptr<Collective> connect_process_group(const DistributedEnv& env, std::chrono::milliseconds timeout) {
  return std::make_shared<GlooCollective>(env, timeout);
}

GradientBuckets::GradientBuckets(std::vector<torch::Tensor> parameters, std::vector<torch::Tensor> buffers,
                                 std::size_t bucket_bytes)
    : params_(std::move(parameters)) {
  for (auto& b : buffers)
    if (b.is_floating_point()) buffers_.push_back(b);  // counters (num_batches_tracked) agree already
  Bucket current;
  auto close = [&] {
    if (current.numel > 0) buckets_.push_back(std::move(current));
    current = Bucket{};
  };
  auto add = [&](std::vector<std::size_t> Bucket::*list, std::size_t i, const torch::Tensor& t) {
    if (current.numel > 0 && static_cast<std::size_t>(current.numel + t.numel()) * sizeof(float) > bucket_bytes) close();
    (current.*list).push_back(i);
    current.numel += t.numel();
    total_bytes_ += static_cast<std::size_t>(t.numel()) * sizeof(float);
  };
  for (std::size_t i = 0; i < params_.size(); ++i) add(&Bucket::params, i, params_[i]);
  for (std::size_t i = 0; i < buffers_.size(); ++i) add(&Bucket::buffers, i, buffers_[i]);
  close();
  if (buckets_.empty()) buckets_.push_back({});
}

double GradientBuckets::all_reduce(Collective& comm, double weight, double buffer_weight, std::vector<double>& extra) {
  const auto t0 = std::chrono::steady_clock::now();
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> flat;
  for (std::size_t b = 0; b < buckets_.size(); ++b) {
    const Bucket& bucket = buckets_[b];
    const bool last = b + 1 == buckets_.size();
    torch::Tensor f = torch::empty({bucket.numel + (last ? static_cast<std::int64_t>(extra.size()) : 0)}, torch::kFloat);
    std::int64_t at = 0;
    for (std::size_t i : bucket.params) {
      const torch::Tensor& p = params_[i];
      torch::Tensor dst = f.slice(0, at, at + p.numel());
      if (p.grad().defined()) dst.copy_(p.grad().reshape({-1})).mul_(weight);
      else dst.zero_();
      at += p.numel();
    }
    for (std::size_t i : bucket.buffers) {
      const torch::Tensor& t = buffers_[i];
      f.slice(0, at, at + t.numel()).copy_(t.reshape({-1})).mul_(buffer_weight);
      at += t.numel();
    }
    if (last)
      for (double x : extra) f[at++] = static_cast<float>(x);
    flat.push_back(std::move(f));
  }
  comm.all_reduce_sum(flat, fmt::format("the all-reduce of the gradients ({} buckets)", buckets_.size()));
  for (std::size_t b = 0; b < buckets_.size(); ++b) {
    const Bucket& bucket = buckets_[b];
    const torch::Tensor& f = flat[b];
    std::int64_t at = 0;
    for (std::size_t i : bucket.params) {
      torch::Tensor& p = params_[i];
      const torch::Tensor src = f.slice(0, at, at + p.numel()).view(p.sizes());
      if (p.grad().defined()) p.mutable_grad().copy_(src);
      else p.mutable_grad() = src.clone();
      at += p.numel();
    }
    for (std::size_t i : bucket.buffers) {
      torch::Tensor& t = buffers_[i];
      t.copy_(f.slice(0, at, at + t.numel()).view(t.sizes()));
      at += t.numel();
    }
    if (b + 1 == buckets_.size())
      for (double& x : extra) x = f[at++].item<double>();
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace fvl

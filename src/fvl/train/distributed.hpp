#pragma once
// Data-parallel training over torch.distributed's C++ API (c10d): a Gloo process group whose
// ranks meet through a c10d::TCPStore, configured from the environment the launcher sets:
//
//   rank, world size,  from torchrun (RANK, WORLD_SIZE, LOCAL_RANK), Open MPI's mpirun, MPICH's
//   local rank         mpiexec or srun: core/launcher.hpp (absent: one process)
//   MASTER_ADDR/PORT   where the store is: hosted by rank 0's process, or, under torchrun
//                      (TORCHELASTIC_USE_AGENT_STORE=True), by torchrun's agent, which every
//                      rank then joins as a client under /worker/attempt_<restart count>, as
//                      torch.distributed's env:// rendezvous does. Without MASTER_ADDR: srun's
//                      first node, or this machine when all ranks run on it; without
//                      MASTER_PORT, 29500 (torchrun's default)
//   GLOO_SOCKET_IFNAME the network interface for Gloo's connections (default: the host name's)
//
// Every operation has a timeout (c10d's: the store's and the process group's), so a rank that
// dies or hangs, or a rendezvous that does not complete, ends every surviving rank with a
// DistributedError naming the rank at fault, never a hang. To name it, the survivors answer a
// roll call in the store; a rank that fails on its own first leaves its error there.

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <torch/torch.h>

namespace fvl {

/// What the launcher says about this process.
struct DistributedEnv {
  int rank = 0, world_size = 1, local_rank = 0;
  std::string master_addr;
  int master_port = 0;
  std::string launcher;      ///< core/launcher.hpp's name of it: "torchrun", "Open MPI", ...
  bool agent_store = false;  ///< torchrun's agent hosts the store
  std::string attempt = "0"; ///< TORCHELASTIC_RESTART_COUNT

  bool distributed() const { return world_size > 1; }
};

/// torchrun's default rendezvous port, fvl's too when MASTER_PORT is not set.
inline constexpr int kDefaultMasterPort = 29500;

/// Reads the variables of the header comment. Without a launcher (or a world of 1) the process
/// trains alone. A missing or malformed variable is an InputError naming it.
DistributedEnv distributed_env_from_environment();

/// A collective failed or timed out, or the rendezvous did; the message names the rank(s).
class DistributedError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The collectives training needs. All ranks call them in the same order.
class Collective {
 public:
  virtual ~Collective() = default;
  virtual int rank() const = 0;
  virtual int world_size() const = 0;
  /// Sums every tensor over the ranks, in place: one all-reduce per tensor, all in flight at once.
  /// `what` names the operation in errors.
  virtual void all_reduce_sum(std::vector<torch::Tensor>& tensors, const std::string& what) = 0;
  /// Copies `root`'s tensors to every rank, in place.
  virtual void broadcast(std::vector<torch::Tensor>& tensors, int root, const std::string& what) = 0;
  virtual void barrier(const std::string& what) = 0;
  /// Tells the other ranks why this one is about to stop (best effort; read by their errors).
  virtual void report_failure(const std::string& message) noexcept = 0;
};

/// Joins the process group of `env` (Gloo over TCP), waiting at most `timeout` for all ranks.
/// Throws DistributedError naming the ranks that did not come.
std::shared_ptr<Collective> connect_process_group(const DistributedEnv& env, std::chrono::milliseconds timeout);

/// Gradients (and float buffers, e.g. batch-norm running statistics) packed into flat buckets of
/// about `bucket_bytes`, so a step costs one all-reduce per bucket rather than one per tensor
/// (DistributedDataParallel's bucketing; its 25 MB default, fvl's models are smaller).
class GradientBuckets {
 public:
  GradientBuckets(std::vector<torch::Tensor> parameters, std::vector<torch::Tensor> buffers,
                  std::size_t bucket_bytes = 4u << 20);

  /// Sums `weight` x this rank's gradients over the ranks into every rank's gradients (a missing
  /// gradient counts as zero), and likewise the buffers weighted by `buffer_weight` (weights that
  /// sum to 1 over the ranks give their weighted mean). `extra` (a few figures, e.g. loss sums)
  /// rides in the last bucket and comes back summed (in float32). Returns the seconds spent.
  double all_reduce(Collective& comm, double weight, double buffer_weight, std::vector<double>& extra);

  std::size_t buckets() const { return buckets_.size(); }
  std::size_t bytes() const { return total_bytes_; }

 private:
  struct Bucket {
    std::vector<std::size_t> params, buffers;  // indices
    std::int64_t numel = 0;
  };
  std::vector<torch::Tensor> params_, buffers_;
  std::vector<Bucket> buckets_;
  std::size_t total_bytes_ = 0;
};

}  // namespace fvl

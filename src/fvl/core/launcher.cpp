#include "fvl/core/launcher.hpp"

#include <cctype>
#include <cstdlib>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/text.hpp"

namespace fvl {

std::optional<std::string> env_value(const char* name) {
  const char* v = std::getenv(name);
  if (!v || !*v) return std::nullopt;
  return std::string(v);
}

std::optional<int> env_integer(const char* name, int min, int max) {
  const auto v = env_value(name);
  if (!v) return std::nullopt;
  const auto x = to_integer(*v);
  if (!x || *x < min || *x > max)
    throw InputError(name, max == INT_MAX ? fmt::format("expected an integer of at least {}, got '{}'", min, *v)
                                          : fmt::format("expected an integer in {}..{}, got '{}'", min, max, *v));
  return x;
}

namespace {

/// One launcher's variables: rank and size both, or neither.
struct Names {
  const char* launcher;
  const char *rank, *size, *local_rank, *local_size;
};

std::optional<LaunchRank> read(const Names& n) {
  const auto rank = env_integer(n.rank, 0);
  const auto size = env_integer(n.size, 1);
  if (!rank && !size) return std::nullopt;
  if (!rank) throw InputError(n.rank, fmt::format("is not set, but {} is ({})", n.size, n.launcher));
  if (size && *rank >= *size)
    throw InputError(n.rank, fmt::format("is {}, outside 0..{} ({} is {})", *rank, *size - 1, n.size, *size));
  LaunchRank r;
  r.rank = *rank;
  r.world_size = size.value_or(0);
  r.local_rank = n.local_rank ? env_integer(n.local_rank, 0).value_or(0) : 0;
  r.single_machine = size == 1 || (size && n.local_size && env_integer(n.local_size, 1) == size);
  r.launcher = n.launcher;
  r.rank_variable = n.rank;
  r.size_variable = n.size;
  return r;
}
}  // namespace

std::optional<LaunchRank> launch_rank_from_environment() {
  // torchrun's variables first: a user who exports them means them, also inside an MPI or Slurm job.
  if (auto r = read({"torchrun", "RANK", "WORLD_SIZE", "LOCAL_RANK", "LOCAL_WORLD_SIZE"})) return r;
  // mpirun inside a Slurm allocation: the MPI variables are the launch, SLURM_PROCID is the batch step's.
  if (auto r = read({"Open MPI", "OMPI_COMM_WORLD_RANK", "OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_LOCAL_RANK",
                     "OMPI_COMM_WORLD_LOCAL_SIZE"}))
    return r;
  if (auto r = read({"MPICH", "PMI_RANK", "PMI_SIZE", "MPI_LOCALRANKID", "MPI_LOCALNRANKS"})) return r;
  // srun: only a job step has SLURM_STEP_NUM_TASKS; a batch script's SLURM_PROCID is not a launch.
  if (env_value("SLURM_STEP_NUM_TASKS")) {
    auto r = read({"srun", "SLURM_PROCID", "SLURM_STEP_NUM_TASKS", "SLURM_LOCALID", nullptr});
    if (r) {
      r->single_machine = r->single_machine || env_integer("SLURM_STEP_NUM_NODES", 1) == 1;
      for (const char* list : {"SLURM_STEP_NODELIST", "SLURM_JOB_NODELIST", "SLURM_NODELIST"})
        if (const auto v = env_value(list)) {
          r->first_host = first_slurm_host(*v, list);
          break;
        }
    }
    return r;
  }
  return std::nullopt;
}

std::string first_slurm_host(const std::string& nodelist, const std::string& where) {
  const auto bad = [&](const std::string& why) {
    return InputError(where, fmt::format("not a Slurm host list ({}): '{}'", why, nodelist));
  };
  // The first entry: up to the first comma outside brackets.
  std::size_t end = 0;
  int depth = 0;
  for (; end < nodelist.size(); ++end) {
    const char c = nodelist[end];
    if (c == '[') ++depth;
    if (c == ']' && --depth < 0) throw bad("']' without '['");
    if (c == ',' && depth == 0) break;
    if (depth > 1) throw bad("nested '['");
  }
  if (depth != 0) throw bad("'[' without ']'");
  const std::string entry = nodelist.substr(0, end);
  const std::size_t open = entry.find('[');
  if (open == std::string::npos) {
    if (entry.empty()) throw bad("no host");
    return entry;
  }
  const std::size_t close = entry.find(']', open);
  if (entry.find('[', close) != std::string::npos) throw bad("more than one range in a host name");
  // The range's first number, its zero padding kept: "[007-012,3]" -> "007".
  const std::string range = entry.substr(open + 1, close - open - 1);
  std::size_t digits = 0;
  while (digits < range.size() && std::isdigit(static_cast<unsigned char>(range[digits]))) ++digits;
  if (digits == 0) throw bad("a range must start with a number");
  if (digits < range.size() && range[digits] != '-' && range[digits] != ',') throw bad("a range holds numbers, '-' and ','");
  return entry.substr(0, open) + range.substr(0, digits) + entry.substr(close + 1);
}

}  // namespace fvl

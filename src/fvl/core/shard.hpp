#pragma once
// Which part of a job one process does when the job is spread over processes or machines:
// shard I of N takes every Nth item of a sorted list, starting at item I. `fvl extract --videos`
// and `fvl simulate` shard by video; the pieces land in one track store (data/store.hpp).

#include <cstddef>
#include <string>

#include "fvl/core/setting.hpp"

namespace fvl {

struct Shard {
  int index = 0;  ///< 0 .. count-1
  int count = 1;  ///< 1: the whole list
  std::string source = "default";  ///< where it came from: "--shard", "SLURM_ARRAY_TASK_ID", ...

  bool sharded() const { return count > 1; }
  /// Item `i` of the sorted list belongs to this shard.
  bool takes(std::size_t i) const { return static_cast<int>(i % static_cast<std::size_t>(count)) == index; }
  /// "shard-I-of-N", as it appears in file names.
  std::string tag() const;
};

/// The shard a process takes. `spec` is the --shard option: "I/N", "N" (the index from the
/// environment), or empty (the environment, else the whole list). The environment, first match:
/// SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN of SLURM_ARRAY_TASK_COUNT (a Slurm job array),
/// the rank and size a launcher gives (core/launcher.hpp: torchrun, mpirun, mpiexec, srun),
/// JOB_COMPLETION_INDEX (a Kubernetes indexed job, which gives no count: give it as --shard N). Bad values are an
/// InputError naming the option or the variable.
Shard resolve_shard(const std::string& spec, const std::string& option = setting("shard"));

}  // namespace fvl

#pragma once
// Which of a launcher's processes this one is, as the launcher says it in the environment. One
// reading of the launchers users have, for data-parallel training (train/distributed.hpp) and for
// sharded jobs (core/shard.hpp). First match:
//
//   RANK, WORLD_SIZE, LOCAL_RANK                    torchrun (or a script that exports them)
//   OMPI_COMM_WORLD_RANK, _SIZE, _LOCAL_RANK,       Open MPI's mpirun / mpiexec
//     _LOCAL_SIZE
//   PMI_RANK, PMI_SIZE, MPI_LOCALRANKID,            MPICH's (Hydra) mpiexec, also Intel MPI
//     MPI_LOCALNRANKS
//   SLURM_PROCID, SLURM_STEP_NUM_TASKS,             srun (a job step). A batch script that is not
//     SLURM_LOCALID, SLURM_STEP_NUM_NODES,          a step has SLURM_PROCID 0 of SLURM_NTASKS too,
//     SLURM_STEP_NODELIST                           but runs once: it is not read as a launch
//
// The launchers that give no address of rank 0 (mpirun, MPICH) leave the rendezvous host to
// MASTER_ADDR, or to this machine when every rank runs on it (local size = world size).

#include <climits>
#include <optional>
#include <string>

namespace fvl {

struct LaunchRank {
  int rank = 0;
  int world_size = 1;  ///< 0: the rank variable is set but not the size (a sharded job may give it)
  int local_rank = 0;
  /// Every rank runs on this machine (the launcher says so: local size = world size, or one node).
  bool single_machine = false;
  std::string launcher;       ///< "torchrun", "Open MPI", "MPICH", "srun"
  std::string rank_variable;  ///< the variables that gave the rank and the size (errors name them)
  std::string size_variable;
  /// The first host of the launch, where rank 0 runs, when the launcher says it (srun's nodelist).
  std::string first_host;
};

/// The launch this process is part of, or nothing when no launcher variables are set. A variable
/// that is set but malformed (not an integer, a rank outside 0..size-1, a size without a rank) is
/// an InputError naming it.
std::optional<LaunchRank> launch_rank_from_environment();

/// The value of the environment variable `name`; nothing when it is unset or empty.
std::optional<std::string> env_value(const char* name);
/// Its value as an integer in min..max; nothing when unset or empty; an InputError naming the
/// variable when it is anything else.
std::optional<int> env_integer(const char* name, int min, int max = INT_MAX);

/// The first host of a Slurm host list ("node[01-04,07],gpu5" -> "node01"; "a,b" -> "a"; "c" ->
/// "c"), the host where a step's rank 0 runs. InputError naming `where` when it is malformed.
std::string first_slurm_host(const std::string& nodelist, const std::string& where);

}  // namespace fvl

#include "fvl/core/shard.hpp"

#include <cstdlib>
#include <optional>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/launcher.hpp"
#include "fvl/core/text.hpp"

namespace fvl {

std::string Shard::tag() const { return fmt::format("shard-{}-of-{}", index, count); }

namespace {

Shard checked(int index, int count, const std::string& source) {
  if (count < 1) throw InputError(source, fmt::format("the number of shards must be at least 1, got {}", count));
  if (index < 0 || index >= count)
    throw InputError(source, fmt::format("shard index {} is outside 0..{} ({} shards)", index, count - 1, count));
  return {index, count, source};
}

/// The index and count the environment gives, if any.
std::optional<Shard> from_environment(std::optional<int> count_given) {
  if (const auto id = env_integer("SLURM_ARRAY_TASK_ID", 0)) {
    const int min = env_integer("SLURM_ARRAY_TASK_MIN", 0).value_or(0);
    const auto count = count_given ? count_given : env_integer("SLURM_ARRAY_TASK_COUNT", 0);
    if (!count) throw InputError("SLURM_ARRAY_TASK_ID", "is set but SLURM_ARRAY_TASK_COUNT is not: give the shards (`shard=N`)");
    return checked(*id - min, *count, "SLURM_ARRAY_TASK_ID");
  }
  // torchrun, mpirun, mpiexec, srun (core/launcher.hpp).
  if (const auto launch = launch_rank_from_environment()) {
    const auto count = count_given ? count_given : launch->world_size > 0 ? std::optional(launch->world_size) : std::nullopt;
    if (!count)
      throw InputError(launch->rank_variable, fmt::format("is set but {} is not: give the shards (`shard=N`)", launch->size_variable));
    return checked(launch->rank, *count, launch->rank_variable);
  }
  if (const auto index = env_integer("JOB_COMPLETION_INDEX", 0)) {
    if (!count_given)
      throw InputError("JOB_COMPLETION_INDEX", "is set but gives no number of shards: give them (`shard=N`)");
    return checked(*index, *count_given, "JOB_COMPLETION_INDEX");
  }
  return std::nullopt;
}
}  // namespace

Shard resolve_shard(const std::string& spec, const std::string& option) {
  if (spec.empty()) return from_environment(std::nullopt).value_or(Shard{});
  const auto slash = spec.find('/');
  if (slash == std::string::npos) {
    const auto count = to_integer(spec);
    if (!count || *count < 1) throw InputError(option, fmt::format("expected I/N or N, got '{}'", spec));
    if (*count == 1) return {0, 1, option};
    if (auto s = from_environment(count)) return *s;
    throw InputError(option, fmt::format("'{}' gives the number of shards only, and no shard index is in the "
                                         "environment (SLURM_ARRAY_TASK_ID, RANK, OMPI_COMM_WORLD_RANK, "
                                         "PMI_RANK, SLURM_PROCID, JOB_COMPLETION_INDEX): give I/{}",
                                         spec, spec));
  }
  const auto index = to_integer(spec.substr(0, slash)), count = to_integer(spec.substr(slash + 1));
  if (!index || !count) throw InputError(option, fmt::format("expected I/N (e.g. 0/4), got '{}'", spec));
  return checked(*index, *count, option);
}

}  // namespace fvl

// libFuzzer target: Slurm host lists (fvl::first_slurm_host, core/launcher.hpp), the value of
// srun's SLURM_STEP_NODELIST from which fvl train takes the host of rank 0. An environment
// variable's value holds no NUL: the input is cut at the first one.
#include <cstring>
#include <string>

#include "fvl/core/launcher.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto* text = reinterpret_cast<const char*>(data);
  const std::string value(text, strnlen(text, size));
  fvl::fuzz::expect_parsed_or_input_error([&] {
    const std::string host = fvl::first_slurm_host(value, "SLURM_STEP_NODELIST");
    if (host.empty() || host.find_first_of("[],") != std::string::npos) std::abort();  // a host name, always
  });
  return 0;
}

// libFuzzer target: Middlebury .flo files (fvl::read_flo, data/flo.hpp).
#include "fvl/data/flo.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "flow.flo");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::read_flo(file); });
  return 0;
}

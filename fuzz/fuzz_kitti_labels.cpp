// libFuzzer target: KITTI tracking label_02 files (fvl::kitti::read_labels).
#include "fvl/data/kitti.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "label_02/0000.txt");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::kitti::read_labels(file); });
  return 0;
}

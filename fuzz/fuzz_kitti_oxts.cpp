// libFuzzer target: KITTI oxts files (fvl::kitti::read_oxts) turned into ego poses.
#include "fvl/data/kitti.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "oxts.txt");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::kitti::oxts_to_poses(fvl::kitti::read_oxts(file)); });
  return 0;
}

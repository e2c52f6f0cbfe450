// libFuzzer target: KITTI calib files (fvl::kitti::read_calib) and the camera they give.
#include "fvl/data/kitti.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "calib.txt");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::kitti::read_calib(file).camera(1242, 375); });
  return 0;
}

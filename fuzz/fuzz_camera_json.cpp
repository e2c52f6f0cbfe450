// libFuzzer target: camera files, JSON or KITTI calib (fvl::perception::read_camera), with and
// without the frames' size.
#include "fvl/perception/odometry.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "camera.json");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::perception::read_camera(file, 0, 0); });
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::perception::read_camera(file, 1242, 375); });
  return 0;
}

// libFuzzer target: pose text files, 3x4, 4x4 and TUM lines (fvl::perception::read_pose_file),
// and the ground poses made from them.
#include "fvl/perception/odometry.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "poses.txt");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::perception::ground_poses(fvl::perception::read_pose_file(file), 0.05); });
  return 0;
}

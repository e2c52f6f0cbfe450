// libFuzzer target: ground-pose files "frame yaw x z" (fvl::perception::read_ground_pose_file),
// re-based on the first pose as read_ego_poses does.
#include "fvl/perception/odometry.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "ego_poses.txt");
  fvl::fuzz::expect_parsed_or_input_error(
      [&] { fvl::perception::rebase_on_first(fvl::perception::read_ground_pose_file(file)); });
  return 0;
}

// libFuzzer target: a sequence's track file, recognised by content (fvl::kitti::read_track_file):
// KITTI tracking labels or a tracker's results (17 to 19 fields), or MOT Challenge results.
#include "fvl/data/kitti.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "tracks/0000.txt");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::kitti::read_track_file(file); });
  return 0;
}

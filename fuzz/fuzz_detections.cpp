// libFuzzer target: MOT Challenge and KITTI-detector detection files (fvl::read_detections), in
// each of its formats.
#include "fvl/data/detections.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "det.txt");
  for (const auto format : {fvl::DetectionFormat::Auto, fvl::DetectionFormat::Mot, fvl::DetectionFormat::KittiDetector})
    fvl::fuzz::expect_parsed_or_input_error([&] { fvl::read_detections(file, format); });
  return 0;
}

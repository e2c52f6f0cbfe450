// libFuzzer target: one .npz track file of a track store: the zip and .npy layer (fvl::read_npz)
// and the track made of its arrays (fvl::track_from_npz, then Track::validate).
#include "fvl/data/npz.hpp"
#include "fvl/data/store.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "track.npz");
  fvl::fuzz::expect_parsed_or_input_error([&] {
    fvl::Track t = fvl::track_from_npz(fvl::read_npz(file), file.string());
    t.video = "v";
    t.width = 1242;
    t.height = 375;
    t.fps = 10;
    t.validate(file.string());
  });
  return 0;
}

// libFuzzer target: a track store's metadata, store.json (fvl::read_track_store), over a fixed
// tracks/ folder of two valid track files, so the fuzzer spends its time on the JSON, the listing
// and the cross-checks between store.json and the tracks (frame counts, videos, files).
#include "fvl/data/store.hpp"
#include "fuzz_common.hpp"
#include "store_tracks.hpp"

namespace {

const std::filesystem::path& store_dir() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path d = fvl::fuzz::scratch_dir() / "store";
    fvl::fuzz::write_store_tracks(d);
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::filesystem::path dir = store_dir();
  fvl::fuzz::write_input(data, size, "store/store.json");
  fvl::fuzz::expect_parsed_or_input_error([&] { fvl::read_track_store(dir); });
  return 0;
}

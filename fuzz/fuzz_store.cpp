// libFuzzer target: a track store's metadata, store.json (fvl::read_track_store), over a fixed
// tracks/ folder of two valid track files, so the fuzzer spends its time on the JSON, the listing
// and the cross-checks between store.json and the tracks (frame counts, videos, files).
#include "fvl/data/npz.hpp"
#include "fvl/data/store.hpp"
#include "fuzz_common.hpp"

namespace {

const std::filesystem::path& store_dir() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path d = fvl::fuzz::scratch_dir() / "store";
    for (int id : {1, 2}) {
      fvl::Track t;
      t.video = "0000";
      t.id = id;
      for (int f = 0; f < 3 + id; ++f) {
        t.frames.push_back(f);
        t.boxes.push_back({100.0 + f, 50.0, 20.0, 10.0});
        t.ego.push_back({0.01 * f, 1.0 * f, 0.0});
      }
      fvl::write_npz(d / fvl::track_file_name(t), fvl::track_to_npz(t));
    }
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

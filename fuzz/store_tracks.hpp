#pragma once
// The two valid track files the store target fuzzes store.json against (fuzz_store.cpp), and
// tests/test_fuzz_regressions.cpp replays its inputs against: one definition, so a committed
// regression input meets the same tracks the fuzzer found it with.

#include <filesystem>

#include "fvl/data/npz.hpp"
#include "fvl/data/store.hpp"

namespace fvl::fuzz {

inline void write_store_tracks(const std::filesystem::path& dir) {
  for (int id : {1, 2}) {
    Track t;
    t.video = "0000";
    t.id = id;
    for (int f = 0; f < 3 + id; ++f) {
      t.frames.push_back(f);
      t.boxes.push_back({100.0 + f, 50.0, 20.0, 10.0});
      t.ego.push_back({0.01 * f, 1.0 * f, 0.0});
    }
    write_npz(dir / track_file_name(t), track_to_npz(t));
  }
}

}  // namespace fvl::fuzz

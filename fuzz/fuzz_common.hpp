#pragma once
// Shared by the fuzz targets: fvl's parsers read files, so each input is written to a file in a
// private temporary folder (in /dev/shm when there is one: no disk I/O per execution) and the
// parser is run on it. A parser may accept the input or throw fvl::InputError; anything else (a
// crash, a sanitizer report, another exception such as std::bad_alloc or nlohmann's type_error
// escaping) is a finding: the exception is not caught, so libFuzzer reports it and saves the input.

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "fvl/core/error.hpp"

namespace fvl::fuzz {

/// This process's scratch folder, removed at exit.
inline const std::filesystem::path& scratch_dir() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path base = std::filesystem::is_directory("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    std::filesystem::path d = base / ("fvl-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch_dir(), ec);
    });
    return d;
  }();
  return dir;
}

/// Writes the fuzzer's bytes to `name` in the scratch folder (or below it) and returns the path.
inline std::filesystem::path write_input(const std::uint8_t* data, std::size_t size, const std::string& name) {
  const std::filesystem::path p = scratch_dir() / name;
  std::filesystem::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return p;
}

/// Runs `parse`; an fvl::InputError is an accepted outcome, but it must name a place.
template <class F>
void expect_parsed_or_input_error(F&& parse) {
  try {
    parse();
  } catch (const fvl::InputError& e) {
    if (std::string_view(e.what()).empty()) std::abort();  // an error that says nothing
  }
}

}  // namespace fvl::fuzz

#pragma once
// Where fvl finds, at run time, what it does not get on the command line: the files it ships
// (pretrained models, the default detector, the benchmarks' Python peer) and the user's data
// folder. No path is compiled in: the same binary works in the build folder, installed under any
// prefix, and after that prefix is moved.

#include <filesystem>
#include <string>
#include <vector>

namespace fvl {

/// The fvl executable itself, for the commands that start it again (fvl demo's stages, the
/// benchmarks' workers): /proc/self/exe, unless set_program_path() named another.
std::filesystem::path program_path();
/// Names the fvl executable for program_path() and share_dir(): for a process that runs fvl's
/// commands without being fvl (the tests run them in forks of a test program).
void set_program_path(const std::filesystem::path& fvl);

/// The folder of the files fvl ships (share/fvl of the install: models/, bench/, python/). Found
/// from the running program's own location: <prefix>/bin/fvl -> <prefix>/share/fvl, as `cmake
/// --install` lays it out; the build folder mirrors that layout (build/share/fvl links to the
/// source tree's folders), so build/fvl and build/tests/test_* find it too. The first candidate
/// when none exists (an error then names it).
std::filesystem::path share_dir();

/// The pretrained models shipped with fvl: the environment variable FVL_MODELS_DIR, else
/// share_dir()/models. models/kitti/*.pt are what `fvl predict` runs when no --model is given.
std::filesystem::path models_dir();

/// The detector used when none is given: YOLOX-Nano (COCO, Apache-2.0), shipped as
/// models_dir()/yolox-nano/yolox_nano.onnx. The path only; it may not exist.
std::filesystem::path default_detector_model();

/// The user's data folder (docs/DATA.md: KITTI tracking, raw and odometry samples, laid out as
/// kitti-tracking/, kitti-raw/, kitti-odometry/), which only the benchmarks read by themselves:
/// `fvl --data-dir DIR`, else the environment variable FVL_DATA_DIR; empty when neither is given.
std::filesystem::path data_dir();
/// `fvl --data-dir`: overrides FVL_DATA_DIR for this process.
void set_data_dir(const std::filesystem::path& dir);

/// What to tell a user whose data folder lacks `what` (a path under data_dir(), or a name):
/// where it was looked for, and how to get and point fvl at it.
std::string missing_data_hint(const std::filesystem::path& what);

}  // namespace fvl

// The installed fvl (cmake --install, make install PREFIX=...): a prefix with bin/fvl and
// share/fvl that still works after it is moved, finding its models and detector beside itself,
// with no path of the source or build tree in the binary; `fvl --version` names the release and
// the commit; the results it writes carry both.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/core/io.hpp"
#include "fvl/core/version.hpp"
#include "support/test_support.hpp"

namespace fs = std::filesystem;
using namespace fvl;

namespace {

/// Runs an installed fvl (not the build's), from `cwd`, with no FVL_* variables.
test::CommandResult run_installed(const fs::path& fvl, const fs::path& cwd, const std::string& args) {
  return test::run_shell(fmt::format("cd '{}' && env -u FVL_MODELS_DIR -u FVL_DATA_DIR '{}' --quiet {}", cwd.string(),
                                     fvl.string(), args));
}

TEST(Install, AMovedPrefixFindsItsModelsAndDetector) {
  test::TempDir dir("fvl-install");
  const fs::path first = dir / "first", moved = dir / "elsewhere" / "fvl";
  auto r = test::run_shell(fmt::format("cmake --install '{}' --prefix '{}'", test::build_dir().string(), first.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* f : {"bin/fvl", "share/fvl/models/kitti/rnn-ed-xoe.pt", "share/fvl/models/kitti/LICENSE.md",
                        "share/fvl/models/yolox-nano/yolox_nano.onnx", "share/fvl/models/yolox-nano/LICENSE",
                        "share/fvl/bench/reference_rnn_ed.py", "share/fvl/python/fvl_torch.py",
                        "share/doc/fvl/LICENSE", "share/doc/fvl/NOTICE", "share/doc/fvl/CITATION.cff"})
    EXPECT_TRUE(fs::exists(first / f)) << f;
  fs::create_directories(moved.parent_path());
  fs::rename(first, moved);
  const fs::path fvl = moved / "bin" / "fvl";

  // Nothing of this checkout is compiled in: the binary finds share/fvl from its own place. Not
  // so under the sanitizers: their reports name the source files, and GCC's prefix maps do not
  // reach those names.
  if (!test::sanitized()) {
    const std::string binary = read_file(fvl);
    for (const fs::path& tree : {test::source_dir(), test::build_dir()})
      EXPECT_EQ(binary.find(tree.string() + "/"), std::string::npos) << "the binary holds " << tree;
  }

  r = run_installed(fvl, dir.path(), "--version");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, version_line() + "\n");

  // A rendered video: the default detector on its frames, then the default models on its boxes.
  const fs::path work = dir / "work";
  fs::create_directories(work);
  r = run_installed(fvl, work, "simulate --out sim --videos 1 --min-seconds 3 --max-seconds 3 --seed 5 --width 640 "
                               "--height 320 --no-stats --jobs 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path video = work / "sim" / "videos" / "sim0000";
  ASSERT_TRUE(fs::exists(video / "gt.txt")) << r.output;
  const fs::path few = dir / "few";  // the detector on 4 frames: it is found and runs, that is all
  fs::create_directories(few);
  for (const char* f : {"000001.png", "000002.png", "000003.png", "000004.png"})
    fs::create_symlink(video / "frames" / f, few / f);
  r = run_installed(fvl, work, fmt::format("detect --frames '{}' --out det.txt", few.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("yolox_nano.onnx"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(moved.string()), std::string::npos) << "the detector of the moved prefix:\n" << r.output;
  EXPECT_TRUE(fs::exists(work / "det.txt")) << r.output;
  r = run_installed(fvl, work, fmt::format("predict --frames '{}' --detections '{}' --no-png --no-video --out pred",
                                           (video / "frames").string(), (video / "gt.txt").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find((moved / "share/fvl/models/kitti").string()), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(work / "pred" / "predictions.csv")) << r.output;

  // What fvl writes when asked: the version and commit in the result; nothing when not asked.
  r = run_installed(fvl, work, "eval --data sim/store --split all --models linear,constaccel --json eval.json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(read_file(work / "eval.json"));
  EXPECT_EQ(j.at("fvl_version"), build_info().version);
  EXPECT_EQ(j.at("fvl_commit"), build_info().commit);
  fs::remove(work / "eval.json");
  const auto before = std::distance(fs::directory_iterator(work), fs::directory_iterator());
  r = run_installed(fvl, work, "eval --data sim/store --split all --models linear,constaccel");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(std::distance(fs::directory_iterator(work), fs::directory_iterator()), before)
      << "fvl eval without --json writes no file";
}

}  // namespace

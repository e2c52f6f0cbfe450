// The pretrained models shipped in models/kitti (fvl predict's default): each loads as the model
// its name says, with the shipped configuration, and predicts better than ConstAccel on the built-in
// world rendered for KITTI's camera, from a seed they were not trained on; the default detector
// ships beside them. This needs no data folder: tests/data/kitti-calib-p2.txt is the camera's
// projection line (KITTI raw, 2011-09-26).
#include <gtest/gtest.h>

#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/core/io.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/train/checkpoint.hpp"
#include "fvl/train/checkpoint_file.hpp"
#include "support/test_support.hpp"

using namespace fvl;
namespace fs = std::filesystem;

namespace {

struct Shipped {
  const char* file;
  const char* model;  // --models name
  const char* row;    // Table II row
};
constexpr Shipped kShipped[] = {{"rnn-ed-x.pt", "x", "RNN-ED-X"},
                                {"rnn-ed-xe.pt", "xe", "RNN-ED-XE"},
                                {"rnn-ed-xo.pt", "xo", "RNN-ED-XO"},
                                {"rnn-ed-xoe.pt", "xoe", "RNN-ED-XOE"},
                                {"conv1d.pt", "conv1d", "Conv1D"}};

fs::path shipped(const char* file) { return test::source_dir() / "models" / "kitti" / file; }

TEST(PretrainedModels, LoadAsTheModelTheirNameSays) {
  std::uintmax_t bytes = 0;
  for (const auto& s : kShipped) {
    ASSERT_TRUE(fs::exists(shipped(s.file))) << shipped(s.file);
    bytes += fs::file_size(shipped(s.file));
    const nlohmann::json header = read_checkpoint_header(shipped(s.file));
    EXPECT_EQ(header.at("version"), kCheckpointVersion) << s.file;
    const ModelConfig c = checkpoint_model(header, shipped(s.file));
    EXPECT_EQ(c.cli_name(), s.model) << s.file;
    EXPECT_EQ(c.hidden, 128) << s.file;
    EXPECT_EQ(c.past, 10) << s.file;
    EXPECT_EQ(c.future, 10) << s.file;
    EXPECT_EQ(load_predictor(shipped(s.file), s.model)->name(), s.row);
  }
  EXPECT_LT(bytes, 10u << 20) << "the shipped models should stay under 10 MB in all";
  // fvl predict finds them beside the build, as an installed fvl finds them beside itself.
  EXPECT_TRUE(fs::equivalent(models_dir(), test::source_dir() / "models"));
  for (const char* f : {"LICENSE.md", "README.md"}) EXPECT_TRUE(fs::exists(test::source_dir() / "models/kitti" / f)) << f;
}

TEST(PretrainedModels, TheDefaultDetectorShipsWithItsLicence) {
  // fvl detect, extract and predict run YOLOX-Nano on frames when no --model is given.
  const fs::path onnx = default_detector_model();
  ASSERT_TRUE(fs::is_regular_file(onnx)) << onnx;
  EXPECT_TRUE(fs::equivalent(onnx, test::source_dir() / "models/yolox-nano/yolox_nano.onnx"));
  EXPECT_EQ(fs::file_size(onnx), 3660092u) << "models/yolox-nano/README.md gives its size and sha256";
  const std::string licence = read_file(onnx.parent_path() / "LICENSE");
  EXPECT_NE(licence.find("Apache License"), std::string::npos);
  EXPECT_NE(licence.find("Version 2.0"), std::string::npos);
  EXPECT_TRUE(fs::exists(onnx.parent_path() / "README.md"));
}

TEST(PretrainedModels, BeatConstAccelOnTheirCameraFromAnUnseenSeed) {
  test::TempDir dir("fvl-pretrained");
  const fs::path calib = test::source_dir() / "tests" / "data" / "kitti-calib-p2.txt";
  auto r = test::run_cli(fmt::format("simulate --camera {} --no-render --no-stats --videos 12 --seed 4242 "
                                     "--train-fraction 1 --out {}",
                                     calib.string(), (dir / "sim").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::string args = fmt::format("eval --data {} --split all --models constaccel", (dir / "sim" / "store").string());
  for (const auto& s : kShipped) args += fmt::format(",{}", s.model);
  for (const auto& s : kShipped) args += fmt::format(" --checkpoint {}={}", s.model, shipped(s.file).string());
  args += " --json " + (dir / "eval.json").string();
  r = test::run_cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(dir / "eval.json");
  const auto table = nlohmann::json::parse(in);
  ASSERT_GT(table.at("windows").get<int>(), 1000) << r.output;
  std::map<std::string, double> fde;
  for (const auto& row : table.at("rows")) fde[row.at("model")] = row.at("all").at("fde");
  ASSERT_TRUE(fde.count("ConstAccel")) << r.output;
  for (const auto& s : kShipped) {
    ASSERT_TRUE(fde.count(s.row)) << s.row << "\n" << r.output;
    EXPECT_LT(fde.at(s.row), 0.8 * fde.at("ConstAccel")) << s.row << "\n" << r.output;
  }
}

}  // namespace

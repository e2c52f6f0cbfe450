// The pretrained models shipped in models/kitti (fvl predict's default): each loads as the model
// its name says, with the shipped configuration, and predicts better than ConstAccel on the built-in
// world rendered for KITTI's camera, from a seed they were not trained on; python/fvl_torch.py
// gives their outputs within 1e-5 (the inputs made here and written as .npz, which
// tests/python/compare_fvl_torch.py reads; skipped without python3-torch); the default detector
// ships beside them. This needs no data folder: tests/data/kitti-calib-p2.txt is the camera's
// projection line (KITTI raw, 2011-09-26).
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/core/io.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/data/npz.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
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
                                {"conv1d.pt", "conv1d", "Conv1D"},
                                {"cvae-x.pt", "cvae-x", "CVAE-X"}};

fs::path shipped(const char* file) { return test::source_dir() / "models" / "kitti" / file; }

/// A tensor as a float32 .npy array.
NpyArray npy(const torch::Tensor& t) {
  const torch::Tensor c = t.contiguous().to(torch::kFloat);
  return NpyArray::from_floats(std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel()),
                               std::vector<std::int64_t>(c.sizes().begin(), c.sizes().end()));
}

/// B windows of a 1242 x 375 camera (KITTI's, the shipped models'): boxes drifting frame to frame,
/// flow of a few pixels, a car turning and driving 5 to 15 m/s.
WindowBatch windows(int b, int past, int future) {
  torch::manual_seed(7);
  WindowBatch w;
  const auto start = torch::stack({torch::rand({b}) * 1000 + 120, torch::rand({b}) * 150 + 110,
                                   torch::rand({b}) * 250 + 20, torch::rand({b}) * 150 + 20}, 1);
  const auto step = torch::randn({b, 1, 4}) * torch::tensor({6.0f, 2.0f, 3.0f, 2.0f});
  w.past_boxes = start.unsqueeze(1) + step * torch::arange(past).to(torch::kFloat).view({1, past, 1}) +
                 torch::randn({b, past, 4});
  w.image_size = torch::tensor({1242.0f, 375.0f}).repeat({b, 1});
  w.past_flow = torch::randn({b, past, 50}) * 4;
  const auto speed = torch::rand({b, 1}) * 1.0 + 0.5, yaw_rate = torch::randn({b, 1}) * 0.03;
  const auto ahead = torch::arange(1, future + 1).to(torch::kFloat).unsqueeze(0);
  w.planned_ego = torch::stack({yaw_rate * ahead, speed * ahead, 0.5 * yaw_rate * speed * ahead * ahead}, 2);
  const auto behind = torch::arange(-past + 1, 1).to(torch::kFloat).unsqueeze(0);  // last row 0
  w.past_ego = torch::stack({yaw_rate * behind, speed * behind, 0.5 * yaw_rate * speed * behind * behind}, 2);
  return w;
}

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
  // The sampling model ships with the spread chosen on its held-out videos.
  const nlohmann::json cvae = read_checkpoint_header(shipped("cvae-x.pt"));
  EXPECT_GT(cvae.at("model").at("spread").get<double>(), 1.0);
  EXPECT_EQ(cvae.at("calibration").at("spread"), cvae.at("model").at("spread"));
  EXPECT_NEAR(cvae.at("calibration").at("coverage").get<double>(), 0.9, 0.01);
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

TEST(PretrainedModels, PythonModuleMatchesTheCppModels) {
  if (std::system("/usr/bin/python3 -c 'import torch, numpy' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "python3-torch is not installed (scripts/install-deps.sh installs it)";
  test::TempDir dir("fvl-python-torch");
  std::vector<fs::path> checkpoints;
  for (const auto& s : kShipped) checkpoints.push_back(shipped(s.file));
  {  // and the Keras architecture (fvl train --arch keras), untrained
    torch::manual_seed(5);
    auto config = ModelConfig::from_cli_name("xoe", 32, 10, 10);
    config.arch = RnnEdArch::Keras;
    checkpoints.push_back(dir / "keras-xoe.pt");
    write_checkpoint(checkpoints.back(), nlohmann::json::object(), *make_model(config));
  }
  for (const char* cvae : {"cvae-x", "cvae-xoe"}) {  // the sampling models, untrained; one with a spread
    torch::manual_seed(6);
    checkpoints.push_back(dir / ("untrained-" + std::string(cvae) + ".pt"));  // not the shipped one's name: NPZ by stem
    auto config = ModelConfig::from_cli_name(cvae, 32, 10, 10);
    if (std::string(cvae) == "cvae-xoe") config.cvae.spread = 1.7;
    write_checkpoint(checkpoints.back(), nlohmann::json::object(), *make_model(config));
  }
  std::string args;
  for (const fs::path& ck : checkpoints) {
    const auto model = load_model(ck);
    const ModelConfig& c = model->config();
    const WindowBatch w = windows(9, c.past, c.future);
    torch::NoGradGuard no_grad;
    const torch::Tensor offsets = model->forward(w);
    NpzArchive a;
    a["past_boxes"] = npy(w.past_boxes);
    a["image_size"] = npy(w.image_size);
    if (c.reads_flow()) a["past_flow"] = npy(w.past_flow);
    if (c.reads_planned_ego()) a["planned_ego"] = npy(w.planned_ego);
    if (c.reads_past_ego()) a["past_ego"] = npy(w.past_ego);
    a["offsets"] = npy(offsets);
    a["boxes"] = npy(offsets_to_boxes(offsets, w));
    if (model->stochastic()) {
      const std::uint64_t seed = 17;
      auto generator = make_generator(seed);
      a["samples"] = npy(LearnedPredictor(model).predict_samples(w, c.future, 5, generator));
      a["sample_seed"] = npy(torch::tensor({static_cast<int64_t>(seed)}));
    }
    const fs::path npz = dir / (ck.stem().string() + ".npz");
    write_npz(npz, a);
    args += fmt::format(" '{}' '{}'", ck.string(), npz.string());
  }
  const auto r = test::run_shell(fmt::format("/usr/bin/python3 '{}' '{}'{}",
                                             (test::source_dir() / "tests/python/compare_fvl_torch.py").string(),
                                             (test::source_dir() / "python").string(), args));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::printf("largest differences, network output and boxes, in normalised image units:\n%s", r.output.c_str());
  std::istringstream lines(r.output);
  std::string path, name;
  double d_offsets = 0, d_boxes = 0, d_samples = 0;
  std::size_t n = 0, sampled = 0;
  while (lines >> path >> name >> d_offsets >> d_boxes >> d_samples) {
    ++n;
    EXPECT_LT(d_offsets, 1e-5) << name << " (" << path << "): the network's output";
    EXPECT_LT(d_boxes, 1e-5) << name << " (" << path << "): the boxes over the image size";
    if (d_samples >= 0) {
      ++sampled;
      EXPECT_LT(d_samples, 1e-5) << name << " (" << path << "): the sampled futures over the image size";
    }
  }
  EXPECT_EQ(sampled, 3u) << "the CVAE checkpoints' sampled futures compared (the shipped one and two made here)";
  EXPECT_EQ(n, checkpoints.size()) << r.output;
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
  args += " --samples 0 --json " + (dir / "eval.json").string();  // the best guesses (the CVAE's too)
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

// Checkpoint files: round trip, and every way a file can be wrong (another model, a changed hidden
// size, truncated, corrupt, foreign, missing) gives an InputError naming the file and the fault.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>

#include <fmt/format.h>
#include <torch/csrc/jit/serialization/import.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::TempDir;
using test::TinyModel;
using test::tiny_config;

fs::path save_tiny(const fs::path& file, const ModelConfig& c, unsigned seed = 3) {
  torch::manual_seed(seed);
  TinyModel model(c);
  nlohmann::json header;
  header["kind"] = "model";
  write_checkpoint(file, header, model);
  return file;
}

using test::input_error;

TEST(Checkpoint, RoundTripRestoresEveryTensor) {
  TempDir dir("fvl-ckpt");
  const ModelConfig c = tiny_config(Variant::XOE, 8);
  const fs::path file = save_tiny(dir / "m.pt", c, 3);
  torch::manual_seed(3);
  TinyModel original(c);
  torch::manual_seed(99);
  TinyModel loaded(c);
  ASSERT_GT(test::max_param_difference(original, loaded), 0.01);  // different before loading
  CheckpointFile ck = read_checkpoint(file);
  load_model_state(loaded, ck);
  EXPECT_EQ(test::max_param_difference(original, loaded), 0.0);
  EXPECT_EQ(ck.header.at("kind"), "model");
  EXPECT_EQ(ck.header.at("version"), kCheckpointVersion);
  EXPECT_EQ(ck.header.at("parameters").size(), 4u);  // input.weight, input.bias, output.weight, output.bias
  EXPECT_EQ(ck.header.at("parameters")[0].at("name"), "input.weight");
  EXPECT_EQ(ck.header.at("parameters")[0].at("shape"), nlohmann::json::array({8, 16}));
  EXPECT_EQ(ck.header.at("buffers")[0].at("name"), "scale");
  EXPECT_FALSE(ck.header.contains("payload_bytes"));
  // The header alone reads the same model.
  const ModelConfig back = checkpoint_model(read_checkpoint_header(file), file);
  EXPECT_EQ(back.variant, Variant::XOE);
  EXPECT_EQ(back.hidden, 8);
  EXPECT_EQ(back.past, 4);
  EXPECT_EQ(back.future, 3);
}

TEST(Checkpoint, WrongVariantNamesBothModels) {
  TempDir dir("fvl-ckpt");
  const fs::path file = save_tiny(dir / "best.pt", tiny_config(Variant::XOE, 8));
  TinyModel other(tiny_config(Variant::XO, 8));
  CheckpointFile ck = read_checkpoint(file);
  const std::string msg = input_error([&] { load_model_state(other, ck); });
  EXPECT_NE(msg.find(file.string()), std::string::npos) << msg;
  EXPECT_NE(msg.find("RNN-ED-XOE hidden 8"), std::string::npos) << msg;
  EXPECT_NE(msg.find("RNN-ED-XO hidden 8 past 4 future 3 was asked"), std::string::npos) << msg;
}

TEST(Checkpoint, ChangedHiddenSizeIsAnError) {
  TempDir dir("fvl-ckpt");
  const fs::path file = save_tiny(dir / "best.pt", tiny_config(Variant::X, 8));
  TinyModel other(tiny_config(Variant::X, 16));
  CheckpointFile ck = read_checkpoint(file);
  const std::string msg = input_error([&] { load_model_state(other, ck); });
  EXPECT_NE(msg.find("RNN-ED-X hidden 8 past 4 future 3, but RNN-ED-X hidden 16 past 4 future 3 was asked"), std::string::npos) << msg;
}

TEST(Checkpoint, OtherBoxInputIsAnError) {
  // The velocity input widens phi_X: a checkpoint of the other box input is refused by name.
  TempDir dir("fvl-ckpt");
  ModelConfig velocity = tiny_config(Variant::X, 8);
  velocity.box_input = BoxInput::PositionVelocity;
  const fs::path file = save_tiny(dir / "best.pt", velocity);
  TinyModel other(tiny_config(Variant::X, 8));
  CheckpointFile ck = read_checkpoint(file);
  const std::string msg = input_error([&] { load_model_state(other, ck); });
  EXPECT_NE(msg.find("RNN-ED-X hidden 8 box input position+velocity past 4 future 3, but RNN-ED-X hidden 8 past 4 future 3 was asked"),
            std::string::npos) << msg;
}

TEST(Checkpoint, ChangedLayoutOfTheSameConfigIsAnError) {
  // Same configuration, different tensors (e.g. written by another version of a model).
  TempDir dir("fvl-ckpt");
  const fs::path file = save_tiny(dir / "best.pt", tiny_config(Variant::X, 8));
  TinyModel other(tiny_config(Variant::X, 8), /*extra_layer=*/true);
  CheckpointFile ck = read_checkpoint(file);
  const std::string msg = input_error([&] { load_model_state(other, ck); });
  EXPECT_NE(msg.find("checkpoint has 4 parameter, the model 6"), std::string::npos) << msg;
}

TEST(Checkpoint, TamperedShapeIsCaughtBeforeCopying) {
  // A header that claims a model the tensors do not match: the shapes are checked per tensor.
  TempDir dir("fvl-ckpt");
  torch::manual_seed(1);
  TinyModel big(tiny_config(Variant::X, 12));
  nlohmann::json header;
  header["model"] = tiny_config(Variant::X, 8).to_json();  // lie about the hidden size
  write_checkpoint(dir / "lie.pt", header, big);
  TinyModel small(tiny_config(Variant::X, 8));
  CheckpointFile ck = read_checkpoint(dir / "lie.pt");
  const std::string msg = input_error([&] { load_model_state(small, ck); });
  EXPECT_NE(msg.find("parameter 'input.weight' is [12, 16] in the checkpoint but [8, 16] in the model"),
            std::string::npos)
      << msg;
}

TEST(Checkpoint, TruncatedFileIsAnErrorAtEveryLength) {
  TempDir dir("fvl-ckpt");
  const fs::path file = save_tiny(dir / "full.pt", tiny_config(Variant::X, 8));
  const std::string bytes = read_file(file);
  std::vector<std::size_t> cuts = {0, 1, 3, 4, 10, 30, 100, bytes.size() / 3, bytes.size() / 2, bytes.size() - 100,
                                   bytes.size() - 22, bytes.size() - 1};
  for (std::size_t cut : cuts) {
    const fs::path part = dir / "part.pt";
    write_file_atomic(part, std::string_view(bytes).substr(0, cut));
    const std::string msg = input_error([&] { read_checkpoint(part); });
    EXPECT_NE(msg.find(part.string()), std::string::npos) << "cut at " << cut << ": " << msg;
    EXPECT_EQ(msg.find("not an InputError"), std::string::npos) << "cut at " << cut << ": " << msg;
    EXPECT_NE(input_error([&] { read_checkpoint_header(part); }).find(part.string()), std::string::npos) << cut;
  }
}

// The offset of `t`'s bytes in a file's bytes (tensors are stored uncompressed in the zip).
std::size_t find_tensor(const std::string& bytes, const torch::Tensor& t) {
  const torch::Tensor c = t.detach().contiguous();
  return bytes.find(std::string(static_cast<const char*>(c.data_ptr()), c.numel() * c.element_size()));
}

TEST(Checkpoint, FlippedByteInTheTensorsIsCorrupt) {
  TempDir dir("fvl-ckpt");
  const ModelConfig c = tiny_config(Variant::X, 8);
  const fs::path file = save_tiny(dir / "m.pt", c, 3);
  torch::manual_seed(3);
  TinyModel model(c);
  std::string bytes = read_file(file);
  const std::size_t at = find_tensor(bytes, model.named_parameters()["output.weight"]);
  ASSERT_NE(at, std::string::npos);
  bytes[at + 5] ^= 0x10;
  write_file_atomic(file, bytes);
  const std::string msg = input_error([&] { read_checkpoint(file); });
  EXPECT_NE(msg.find("corrupt checkpoint"), std::string::npos) << msg;
  EXPECT_NE(msg.find(file.string()), std::string::npos) << msg;
}

TEST(Checkpoint, IsAPlainPyTorchArchiveWithTheConfigInside) {
  // The file is the zip torch::jit::load reads, its tensors named as the model's, the header in
  // extra/fvl.json: what Python's torch.jit.load / torch.load see.
  TempDir dir("fvl-ckpt");
  const ModelConfig c = tiny_config(Variant::XOE, 8);
  const fs::path file = save_tiny(dir / "m.pt", c, 3);
  torch::jit::ExtraFilesMap extra{{"fvl.json", ""}};
  torch::jit::Module m = torch::jit::load(file.string(), torch::kCPU, extra);
  const auto header = nlohmann::json::parse(extra.at("fvl.json"));
  EXPECT_EQ(header.at("format"), "fvl-checkpoint");
  EXPECT_EQ(header.at("model").at("variant"), "xoe");
  torch::manual_seed(3);
  TinyModel model(c);
  std::map<std::string, torch::Tensor> saved;
  for (const auto& p : m.named_parameters()) saved.emplace(p.name, p.value);
  for (const auto& b : m.named_buffers()) saved.emplace(b.name, b.value);
  ASSERT_EQ(saved.size(), model.named_parameters().size() + model.named_buffers().size());
  for (const auto& p : model.named_parameters()) {
    ASSERT_TRUE(saved.count(p.key())) << p.key();
    EXPECT_TRUE(torch::equal(saved.at(p.key()), p.value())) << p.key();
  }
  EXPECT_TRUE(torch::equal(saved.at("scale"), model.named_buffers()["scale"]));
}

TEST(Checkpoint, Version1FilesAreStillRead) {
  // tests/data/checkpoint-v1-xo-h8.pt: RNN-ED-XO hidden 8 as fvl wrote it before 2026-12-17
  // (header line + torch archive), untrained, from torch::manual_seed(3).
  const fs::path file = test::source_dir() / "tests/data/checkpoint-v1-xo-h8.pt";
  const auto loaded = load_model(file);
  EXPECT_EQ(loaded->config().display_name(), "RNN-ED-XO");
  EXPECT_EQ(read_checkpoint_header(file).at("version"), 1);
  torch::manual_seed(3);
  const auto fresh = make_model(ModelConfig::from_cli_name("xo", 8, 10, 10));
  EXPECT_GT(test::max_param_difference(*loaded, *make_model(ModelConfig::from_cli_name("xo", 8, 10, 10))), 0.0);
  EXPECT_EQ(test::max_param_difference(*loaded, *fresh), 0.0);
  // Written again, it is a version 2 file with the same weights.
  TempDir dir("fvl-ckpt");
  write_checkpoint(dir / "v2.pt", {{"kind", "model"}}, *loaded);
  EXPECT_EQ(read_checkpoint_header(dir / "v2.pt").at("version"), 2);
  EXPECT_EQ(test::max_param_difference(*load_model(dir / "v2.pt"), *fresh), 0.0);
}

TEST(Checkpoint, PythonTorchOpensIt) {
  // Python's torch.jit.load and torch.load read the file, state_dict() has the C++ names.
  if (std::system("/usr/bin/python3 -c 'import torch' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "python3-torch is not installed (make test installs it)";
  TempDir dir("fvl-ckpt");
  torch::manual_seed(3);
  const auto model = make_model(ModelConfig::from_cli_name("xoe", 8, 10, 10));
  write_checkpoint(dir / "m.pt", {{"kind", "model"}}, *model);
  std::string expected;
  for (const auto& p : model->named_parameters())
    expected += fmt::format("{} {:.6f}\n", p.key(), p.value().sum().item<double>());
  test::write_text(dir / "expected.txt", expected);
  test::write_text(dir / "read.py", R"(import json, sys, warnings
import torch
extra = {"fvl.json": ""}
m = torch.jit.load(sys.argv[1], _extra_files=extra)
config = json.loads(extra["fvl.json"])
assert config["model"]["variant"] == "xoe", config["model"]
params = dict(m.named_parameters())
assert [p["name"] for p in config["parameters"]] == list(params), (list(params), config["parameters"])
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    again = torch.load(sys.argv[1])
assert set(again.state_dict()) == set(m.state_dict())
with open(sys.argv[2], "w") as out:
    for name, p in params.items():
        out.write("%s %.6f\n" % (name, float(p.sum())))
)");
  const std::string cmd = fmt::format("/usr/bin/python3 {} {} {} 2>&1", (dir / "read.py").string(), (dir / "m.pt").string(),
                                      (dir / "got.txt").string());
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  EXPECT_EQ(read_file(dir / "got.txt"), expected);
}

TEST(Checkpoint, ForeignFilesAreNotCheckpoints) {
  TempDir dir("fvl-ckpt");
  // A plain torch archive (what torch::save writes), a text file, an empty file.
  torch::save(torch::ones({3}), (dir / "torch.pt").string());
  test::write_text(dir / "notes.txt", "hello\nworld\n");
  test::write_text(dir / "empty.pt", "");
  test::write_text(dir / "json.pt", "fvl-checkpoint\n{\"format\": \"something-else\"}\n");
  test::write_text(dir / "newer.pt", "fvl-checkpoint\n{\"format\": \"fvl-checkpoint\", \"version\": 99}\n");
  for (const char* name : {"torch.pt", "notes.txt", "empty.pt", "json.pt"}) {
    const std::string msg = input_error([&] { read_checkpoint(dir / name); });
    EXPECT_NE(msg.find("not an fvl checkpoint"), std::string::npos) << name << ": " << msg;
    EXPECT_NE(msg.find(name), std::string::npos) << msg;
  }
  EXPECT_NE(input_error([&] { read_checkpoint(dir / "newer.pt"); }).find("version 99 is not supported"),
            std::string::npos);
  EXPECT_NE(input_error([&] { read_checkpoint(dir / "missing.pt"); }).find("no such checkpoint"), std::string::npos);
  EXPECT_NE(input_error([&] { read_checkpoint_header(dir / "missing.pt"); }).find("no such checkpoint"),
            std::string::npos);
}

TEST(Checkpoint, CorruptHeaderJsonIsAnError) {
  TempDir dir("fvl-ckpt");
  test::write_text(dir / "bad.pt", "fvl-checkpoint\n{\"format\": \"fvl-checkpoint\", \"vers\n");
  EXPECT_NE(input_error([&] { read_checkpoint(dir / "bad.pt"); }).find("corrupt checkpoint header"),
            std::string::npos);
}

TEST(Checkpoint, LoadPredictorNeedsARunFolderOrAFile) {
  TempDir dir("fvl-ckpt");
  fs::create_directories(dir / "empty-run");
  std::string msg = input_error([&] { load_predictor(dir / "empty-run"); });
  EXPECT_NE(msg.find("not a training run folder: it has no best.pt"), std::string::npos) << msg;
  msg = input_error([&] { load_predictor(dir / "nowhere"); });
  EXPECT_NE(msg.find("no such checkpoint or training run folder"), std::string::npos) << msg;
  EXPECT_EQ(best_checkpoint(dir / "run"), dir / "run" / "best.pt");
}

TEST(Checkpoint, LoadPredictorChecksTheExpectedModel) {
  TempDir dir("fvl-ckpt");
  save_tiny(dir / "xoe" / "best.pt", tiny_config(Variant::XOE, 8));
  const std::string msg = input_error([&] { load_predictor(dir / "xoe", "xo"); });
  EXPECT_NE(msg.find("checkpoint is RNN-ED-XOE hidden 8 past 4 future 3, but `models=xo` was asked"),
            std::string::npos)
      << msg;
  EXPECT_NE(msg.find((dir / "xoe" / "best.pt").string()), std::string::npos) << msg;
}

TEST(Checkpoint, Fnv1aKnownValues) {
  // Published FNV-1a 64 test vectors.
  EXPECT_EQ(fnv1a64(""), 0xcbf29ce484222325ull);
  EXPECT_EQ(fnv1a64("a"), 0xaf63dc4c8601ec8cull);
  EXPECT_EQ(fnv1a64("foobar"), 0x85944171f73967e8ull);
}

}  // namespace
}  // namespace fvl

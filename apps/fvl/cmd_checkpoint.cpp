// `fvl checkpoint`: what a checkpoint holds (model, epoch, validation figures, training settings),
// and `--convert` to rewrite an older file (version 1) as the current PyTorch-readable format.
#include <cstdio>

#include <fmt/format.h>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"

namespace fvl::cli {
namespace cmd_checkpoint {
namespace {

namespace fs = std::filesystem;

struct CheckpointOptions {
  std::string file, convert;
};

void run(const CheckpointOptions& o) {
  const fs::path file = fs::is_directory(o.file) ? best_checkpoint(o.file) : fs::path(o.file);
  CheckpointFile ck = read_checkpoint(file);
  const ModelConfig config = checkpoint_model(ck.header, file);
  std::int64_t count = 0;
  for (const auto& [name, t] : ck.parameters) count += t.numel();
  std::printf("%s: %s, %lld parameters (format version %d, %s)\n", file.c_str(), describe_model(config).c_str(),
              static_cast<long long>(count), ck.header.value("version", 0),
              ck.has_training_state ? "a training state: fvl train --resume reads it" : "a model");
  const auto text = [&](const char* key) {
    const auto it = ck.header.find(key);
    return it != ck.header.end() && it->is_string() ? it->get<std::string>() : std::string();
  };
  if (!text("fvl_version").empty())
    std::printf("  written by: fvl %s (commit %s)\n", text("fvl_version").c_str(), text("fvl_commit").c_str());
  else
    std::printf("  written by: an fvl before 0.5.0 (no version recorded)\n");
  if (ck.header.contains("epoch")) std::printf("  epoch:      %d\n", ck.header.at("epoch").get<int>());
  if (ck.header.contains("stats")) std::printf("  validation: %s\n", ck.header.at("stats").dump().c_str());
  if (ck.header.contains("train")) std::printf("  training:   %s\n", ck.header.at("train").dump().c_str());
  if (ck.header.contains("run") && ck.header.at("run").contains("data"))
    std::printf("  data:       %s\n", ck.header.at("run").at("data").dump().c_str());
  if (o.convert.empty()) return;
  if (fs::exists(o.convert) && fs::equivalent(o.convert, file))
    throw InputError(o.convert, "--convert must name a new file, not the checkpoint itself");
  // Rebuild the model from the file and write it again: the tensors are checked on the way.
  const auto model = load_model(file);
  nlohmann::json header = ck.header;
  for (const char* k : {"format", "version", "parameters", "buffers"}) header.erase(k);
  header["kind"] = "model";  // the optimizer state is not carried over
  write_checkpoint(o.convert, header, *model);
  std::printf("wrote %s (format version %d: torch.jit.load reads it, the configuration in extra/fvl.json)\n",
              o.convert.c_str(), kCheckpointVersion);
}

RegisterCommand reg(42, [](CLI::App& app) {
  auto* cmd = app.add_subcommand("checkpoint", "What a checkpoint (or a run folder's best.pt) holds; --convert rewrites "
                                               "it in the current format, which Python's torch.jit.load reads");
  static CheckpointOptions o;
  cmd->add_option("file", o.file, "Checkpoint file or training run folder")->required();
  cmd->add_option("--convert", o.convert, "Write the model (not the optimizer state) to this file in the current format");
  cmd->callback([] { run(o); });
});

}  // namespace
}  // namespace cmd_checkpoint
}  // namespace fvl::cli

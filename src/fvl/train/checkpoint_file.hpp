#pragma once
// The checkpoint file of a learned model. Two text lines, then a torch archive:
//
//   fvl-checkpoint\n
//   {"format": "fvl-checkpoint", "version": 1, "model": {...}, "parameters": [...], ...,
//    "payload_bytes": N, "payload_fnv1a64": "..."}\n
//   <N bytes: a torch::serialize archive (zip) with the tensors: p0, p1, ... the parameters and
//    b0, b1, ... the buffers in the order the header lists them; "optimizer" (Adam's state) and
//    "torch_rng" (the CPU generator) when the file can resume training>
//
// The header is read and checked (magic, format, version, payload size and checksum, the model
// configuration and every tensor's name and shape) before torch reads a byte, so a truncated,
// corrupt or foreign file, or a checkpoint of another model, is an InputError naming the file and
// the mismatch, never a crash or a silently reshaped model.
//
// In Python the payload is torch.jit.load-able after the first two lines:
//   data = open("best.pt", "rb").read(); payload = data.split(b"\n", 2)[2]

#include <filesystem>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/models/model.hpp"

namespace fvl {

inline constexpr const char* kCheckpointMagic = "fvl-checkpoint";
inline constexpr int kCheckpointVersion = 1;

/// A checkpoint read back: its header (payload_* keys removed) and its tensors.
struct CheckpointFile {
  std::filesystem::path path;
  nlohmann::json header;
  std::string payload;                      ///< the archive bytes (kept alive for `archive`)
  torch::serialize::InputArchive archive;
};

/// Writes header + archive atomically (temporary file beside `file`, then rename).
void write_checkpoint(const std::filesystem::path& file, nlohmann::json header,
                      torch::serialize::OutputArchive& archive);

/// Reads only the header (cheap: the model and epoch of a file without loading its tensors).
nlohmann::json read_checkpoint_header(const std::filesystem::path& file);

/// Reads and verifies a whole checkpoint.
CheckpointFile read_checkpoint(const std::filesystem::path& file);

/// The model configuration a checkpoint header holds.
ModelConfig checkpoint_model(const nlohmann::json& header, const std::filesystem::path& file);

/// Throws InputError when `found` (read from `file`) differs from `wanted` in kind, variant, hidden
/// size or window lengths: "checkpoint run/best.pt is RNN-ED-XOE hidden 512, but RNN-ED-XO hidden
/// 512 was asked (--model xo)". `asked` says where `wanted` came from.
void check_model_matches(const ModelConfig& found, const ModelConfig& wanted,
                         const std::filesystem::path& file, const std::string& asked);

/// "RNN-ED-XOE hidden 512" (and past/future when not the default 10/10).
std::string describe_model(const ModelConfig& config);

/// Adds the model's parameters and buffers to `archive` (p0.., b0..) and their names and shapes
/// to `header` ("parameters", "buffers"), with its configuration ("model").
void save_model_state(const FutureModel& model, nlohmann::json& header,
                      torch::serialize::OutputArchive& archive);

/// Copies a checkpoint's tensors into `model` (same configuration, checked by name and shape).
void load_model_state(FutureModel& model, CheckpointFile& file);

/// Builds the model a checkpoint holds (make_model) and loads its weights, in eval mode.
std::shared_ptr<FutureModel> load_model(const std::filesystem::path& file);

/// 64-bit FNV-1a, the payload checksum.
std::uint64_t fnv1a64(std::string_view bytes);

}  // namespace fvl

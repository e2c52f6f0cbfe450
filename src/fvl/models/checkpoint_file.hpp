#pragma once
// The checkpoint file of a learned model: a plain PyTorch archive (version 2), which Python opens
// with torch.jit.load (torch.load dispatches to it):
//
//   extra = {"fvl.json": ""}
//   m = torch.jit.load("best.pt", _extra_files=extra)
//   config = json.loads(extra["fvl.json"])       # the header below
//   m.state_dict()                                # the model's tensors, named as in C++ (below)
//
// Inside the zip (written by torch::jit::ExportModule):
//   data.pkl, data/N        the root module: the model's parameters and buffers, in submodules named
//                           as the C++ model's (enc_box.gru.weight_ih_l0, ...), so state_dict() keys
//                           equal FutureModel::named_parameters()/named_buffers() names
//   extra/fvl.json          the header: {"format": "fvl-checkpoint", "version": 2, "kind": "model" |
//                           "state", "model": {the ModelConfig}, "parameters": [{"name", "shape"}],
//                           "buffers": [...], "tensors_fnv1a64": "...", "epoch", "stats", "train",
//                           "run", ...}
//   extra/training_state.pt (kind "state" only: last.pt) a torch archive with "optimizer" (Adam's
//                           state) and "torch_rng" (the CPU generator), for `fvl train --resume`
//
// Version 1 (fvl before 2026-12-17: a line "fvl-checkpoint", a JSON header line, then a
// torch::serialize archive with tensors p0, p1, ... b0, ... in the header's order) is still read.
//
// The header is checked (format, version, the model configuration and every tensor's name and
// shape, the tensors' checksum) before a tensor is copied, so a truncated, corrupt or foreign file,
// or a checkpoint of another model, is an InputError naming the file and the mismatch, never a
// crash or a silently reshaped model.

#include <filesystem>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/models/model.hpp"

namespace fvl {

inline constexpr const char* kCheckpointMagic = "fvl-checkpoint";
inline constexpr int kCheckpointVersion = 2;

/// A checkpoint read back (either version): its header and its tensors.
struct CheckpointFile {
  std::filesystem::path path;
  nlohmann::json header;  ///< as written ("format", "version", "model", ...; no checksums)
  /// The model's tensors, named as FutureModel::named_parameters()/named_buffers(), in saved order.
  std::vector<std::pair<std::string, torch::Tensor>> parameters, buffers;
  /// A training state's "optimizer" and "torch_rng" (kind "state"); empty otherwise.
  bool has_training_state = false;
  std::string training_bytes;  ///< the archive's bytes (kept alive for `training_state`)
  torch::serialize::InputArchive training_state;
};

/// Writes `model`'s tensors with `header`, and `training_state` when given (a resumable last.pt),
/// atomically (temporary file beside `file`, then rename). Adds to `header` the format, version,
/// tensor names and shapes and their checksum, and "model" (the model's configuration) unless the
/// caller set one.
void write_checkpoint(const std::filesystem::path& file, nlohmann::json header, const FutureModel& model,
                      torch::serialize::OutputArchive* training_state = nullptr);

/// The same for any module (the ego-motion predictor): `header` must hold "model" (its
/// configuration, with a "kind" naming it).
void write_module_checkpoint(const std::filesystem::path& file, nlohmann::json header, const torch::nn::Module& module,
                             torch::serialize::OutputArchive* training_state = nullptr);

/// Reads only the header (cheap: the model and epoch of a file without loading its tensors).
nlohmann::json read_checkpoint_header(const std::filesystem::path& file);

/// Reads and verifies a whole checkpoint.
CheckpointFile read_checkpoint(const std::filesystem::path& file);

/// The model configuration a checkpoint header holds. An ego-motion predictor's checkpoint (model
/// kind "ego") is an InputError saying so: it is not a box model.
ModelConfig checkpoint_model(const nlohmann::json& header, const std::filesystem::path& file);

/// Throws InputError when `found` (read from `file`) differs from `wanted` in kind, variant, hidden
/// size or window lengths: "checkpoint run/best.pt is RNN-ED-XOE hidden 512, but RNN-ED-XO hidden
/// 512 was asked (--model xo)". `asked` says where `wanted` came from.
void check_model_matches(const ModelConfig& found, const ModelConfig& wanted,
                         const std::filesystem::path& file, const std::string& asked);

/// "RNN-ED-XOE hidden 512" (and past/future when not the default 10/10).
std::string describe_model(const ModelConfig& config);

/// Copies a checkpoint's tensors into `model` (same configuration, checked by name and shape).
void load_model_state(FutureModel& model, CheckpointFile& file);

/// Copies a checkpoint's tensors into any module, checked by name and shape (the caller checks
/// the configuration). `model_name` is for the errors.
void load_module_tensors(torch::nn::Module& module, CheckpointFile& file, const std::string& model_name);

/// Builds the model a checkpoint holds (make_model) and loads its weights, in eval mode.
std::shared_ptr<FutureModel> load_model(const std::filesystem::path& file);

/// 64-bit FNV-1a, the tensors' checksum.
std::uint64_t fnv1a64(std::string_view bytes);

}  // namespace fvl

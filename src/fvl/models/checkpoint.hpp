#pragma once
// Loading models from checkpoints: the best model of a training run as a Predictor, the future
// ego-motion predictor, and which of the two a checkpoint holds (by the model kind its header
// records). The format itself is checkpoint_file.hpp; this is its public face.

#include <filesystem>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "fvl/models/ego_model.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

/// The file holding the best model of a training run folder (`fvl train --out DIR`).
std::filesystem::path best_checkpoint(const std::filesystem::path& run_dir);

/// Loads a checkpoint (a file, or a run folder: its best model) as a Predictor. A missing,
/// truncated or foreign file is an InputError naming it.
std::unique_ptr<Predictor> load_predictor(const std::filesystem::path& checkpoint);

/// The same, checking that the checkpoint holds the model `expected_model` names (a --models
/// name: "xoe", "conv1d"); another model is an InputError naming both.
std::unique_ptr<Predictor> load_predictor(const std::filesystem::path& checkpoint, const std::string& expected_model);

// --- The future ego-motion predictor (models/ego_model.hpp) ---------------------------------------

/// Writes the model as an fvl checkpoint (model kind "ego") with `extra` in the header. Atomic.
void save_ego_model(const std::filesystem::path& file, const EgoModel& model, const nlohmann::json& extra = {});

/// Loads an ego-motion predictor from a checkpoint file or a run folder (its best.pt), in eval
/// mode. A box model's checkpoint is an InputError naming the file and saying what it is.
std::shared_ptr<EgoModel> load_ego_model(const std::filesystem::path& checkpoint);

/// The ego-motion predictor `spec` names (--ego-model): "constvel", constant velocity and yaw rate
/// (nothing to train or load: on the real KITTI videos' visual odometry it beat the Ego-GRU
/// trained on the simulator's true poses), or a checkpoint file or run folder as load_ego_model
/// reads it.
std::shared_ptr<EgoPredictor> load_ego_predictor(const std::string& spec);
inline constexpr const char* kConstantVelocityEgoName = "constvel";

/// Whether a checkpoint file or run folder holds an ego-motion predictor (reads the header only;
/// false for a missing or unreadable file).
bool is_ego_checkpoint(const std::filesystem::path& checkpoint);

}  // namespace fvl

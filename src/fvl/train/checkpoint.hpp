#pragma once
// What evaluation needs from training runs: the best model of a run as a Predictor.
// (The checkpoint format itself is train/checkpoint_file.hpp; this is its public face.)

#include <filesystem>
#include <memory>
#include <string>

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

}  // namespace fvl

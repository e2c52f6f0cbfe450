#pragma once
// One entry point for the data a user points fvl at: a track store folder (store.json) or a KITTI
// tracking folder (label_02/, or a tracker's results beside it: kitti::LoadOptions::tracks).
// Every command that takes --data goes through here.

#include <filesystem>
#include <string>

#include "fvl/data/kitti.hpp"
#include "fvl/data/track.hpp"

namespace fvl {

struct DatasetOptions {
  kitti::LoadOptions kitti;  ///< classes, truncation/occlusion filters, sequences
  /// The data feeds a model that reads the flow feature O_t: flow written under an older
  /// convention is then an error (data/store.hpp); otherwise it is dropped.
  bool needs_flow = false;
};

/// Loads and validates; throws InputError naming the path when it is neither kind, or when KITTI's
/// track folders or oxts are given for a track store. `summary` receives what a KITTI folder's
/// reader kept and skipped (left empty for a track store).
TrackSet load_dataset(const std::filesystem::path& path, const DatasetOptions& options = {},
                      kitti::LoadSummary* summary = nullptr);

/// "test", "train" or "all" from the command line.
enum class SplitSelection { Train, Test, All };
SplitSelection parse_split_selection(const std::string& s);
/// The tracks of the selected split(s).
TrackSet select_split(const TrackSet& set, SplitSelection which);

}  // namespace fvl

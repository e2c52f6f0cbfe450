#pragma once
// One entry point for the data a user points fvl at: a track store folder (store.json) or a KITTI
// tracking folder (label_02/). Every command that takes --data goes through here.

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

/// Loads and validates; throws InputError naming the path when it is neither kind.
TrackSet load_dataset(const std::filesystem::path& path, const DatasetOptions& options = {});

/// "test", "train" or "all" from the command line.
enum class SplitSelection { Train, Test, All };
SplitSelection parse_split_selection(const std::string& s);
/// The tracks of the selected split(s).
TrackSet select_split(const TrackSet& set, SplitSelection which);

}  // namespace fvl

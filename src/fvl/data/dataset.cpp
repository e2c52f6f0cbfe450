#include "fvl/data/dataset.hpp"

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/data/store.hpp"

namespace fvl {

TrackSet load_dataset(const std::filesystem::path& path, const DatasetOptions& options, kitti::LoadSummary* summary) {
  if (!std::filesystem::exists(path)) throw InputError(path.string(), "does not exist");
  if (summary) *summary = kitti::LoadSummary{};
  if (is_track_store(path)) {
    // A store's tracks and poses are its own; the KITTI folder's options would be silently ignored.
    if (!options.kitti.tracks.empty())
      throw InputError(path.string(), "is a track store: `tracks` take the place of a KITTI folder's label_02/");
    if (!options.kitti.oxts.empty())
      throw InputError(path.string(), "is a track store: `oxts` gives a KITTI folder's sequences their oxts");
    TrackSet set = read_track_store(path);
    apply_flow_convention(set, options.needs_flow, path);
    return set;
  }
  if (kitti::is_kitti_folder(path) || !options.kitti.tracks.empty()) return kitti::load(path, options.kitti, summary);
  throw InputError(path.string(), "is neither a track store (no store.json) nor a KITTI tracking folder (no label_02/; "
                                  "a tracker's results: `tracks=DIR`)");
}

SplitSelection parse_split_selection(const std::string& s) {
  if (s == "train") return SplitSelection::Train;
  if (s == "test") return SplitSelection::Test;
  if (s == "all") return SplitSelection::All;
  throw InputError(setting("split"), "expected train, test or all, got '" + s + "'");
}

TrackSet select_split(const TrackSet& set, SplitSelection which) {
  switch (which) {
    case SplitSelection::Train: return set.subset(Split::Train);
    case SplitSelection::Test: return set.subset(Split::Test);
    case SplitSelection::All: break;
  }
  return set;
}

}  // namespace fvl

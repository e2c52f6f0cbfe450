#pragma once
// `fvl extract`: the pipeline with a track-store sink. Per video, the perception half
// (perception.hpp: detections -> SORT -> flow and O_t -> ego poses) runs over the frames and its
// tracks go to the track store (data/store.hpp). The runner over many videos: one progress task
// (core/progress.hpp) per video, videos in parallel (--jobs), a failing video reported and skipped while the others
// finish, videos already in the store skipped, the settings recorded in the store.

#include <filesystem>
#include <string>
#include <vector>

#include "fvl/perception/extract.hpp"
#include "fvl/pipeline/perception.hpp"

namespace fvl {
class Progress;
}

namespace fvl::pipeline {

/// Runs the perception over one video and returns its tracks. Throws InputError naming the file
/// at fault (an unreadable frame, a missing or malformed detections file, a frame of another
/// size). `concurrent`: the detector and the motion on their own threads (same result).
ExtractedVideo extract_video(const perception::VideoInput& input, const perception::ExtractOptions& options,
                             Progress* progress = nullptr, bool concurrent = true);

struct VideoOutcome {
  std::string name;
  enum Status { Done, Skipped, Failed } status = Done;
  std::string message;  ///< the error for Failed; a summary for Done
  int tracks = 0, frames = 0;
  double seconds = 0;
  StageSeconds stages;  ///< of a Done video
};

/// Extracts every video not yet in the store at `store_dir` (unless `replace`), `jobs` at a time,
/// adding each to the store as soon as it is done (so an interrupted run keeps what it finished).
/// A video that fails is reported in its outcome and the others go on. `store_part` names this
/// process's metadata file when several write the store at once (TrackStoreWriter; a shard's tag).
/// Holds the store's lock (core/lock.hpp) and removes the temporaries killed runs left in it; a
/// stop request (core/stop.hpp) abandons the videos in progress and throws Stopped. The store
/// records the settings (extract.json) and refuses a later run with other ones.
std::vector<VideoOutcome> run_extraction(const std::vector<perception::VideoInput>& videos,
                                         const perception::ExtractOptions& options,
                                         const std::filesystem::path& store_dir, int jobs, bool replace = false,
                                         const std::string& store_part = "");

/// Adds one extracted video to the store at `store_dir` (as run_extraction does for each: the
/// store's lock held, the settings checked and recorded), replacing it with `replace`.
void store_video(const std::filesystem::path& store_dir, const ExtractedVideo& video,
                 const perception::ExtractOptions& options, bool replace);

/// The store's record of extraction settings: checks that `settings` agree with what the videos
/// in `store_dir` were extracted with (unless `replace`), InputError naming the record and the
/// first setting that differs otherwise.
void check_extraction_settings(const std::filesystem::path& store_dir, const nlohmann::json& settings, bool replace);
/// Writes the record (extract.json, or extract.<part>.json for a shard) atomically.
void record_extraction_settings(const std::filesystem::path& store_dir, const std::string& store_part,
                                const nlohmann::json& settings);

}  // namespace fvl::pipeline

#pragma once
// The track store: a folder with one .npz per track, with the keys of the published HEV-I
// features, and a metadata file store.json listing the videos (image size, fps, source, split)
// and the tracks. numpy reads it: np.load("tracks/0001_000003.npz")["bbox"].
//
//   store.json                 {"format": "fvl-track-store", "version": 1, "videos": [...], "tracks": [...]}
//                              each video: name, width, height, fps, source, split, and
//                              flow_convention (what O_t means: data/track.hpp's kFlowConvention)
//   tracks/<video>_<id>.npz    frame_id (N,) int64; bbox (N, 4) float32 cx, cy, w, h pixels;
//                              flow (N, 5, 5, 2) float32, when known; ego_motion (N, 3) float64
//                              [yaw, x, z] pose of the camera car per frame, when known;
//                              interpolated (N,) uint8, 1 for gap-filled boxes, when there are any
//
// Stores of older fvl versions have no flow_convention: their O_t came from frames t and t+1.
// They are still read (boxes and ego poses are unchanged), but their flow is refused for models
// that read it and dropped for the others (apply_flow_convention), so it is never mixed silently
// with flow of the current convention.
//
// store.json is the commit point: it is written last, atomically, and only the tracks it lists
// are read, so an interrupted write leaves the previous store readable and whole.
//
// A store written by several processes at once (`fvl extract --shard I/N`, one per machine) has
// one metadata file per writer beside store.json, store.shard-I-of-N.json, in the same format and
// listing that shard's videos; the track files of all go to tracks/ (their names carry the video,
// so shards never write the same file). Readers take the union of all metadata files, videos in
// name order, as one store; a video listed twice is an error. `fvl store merge` folds the shard
// files into store.json (merge_track_store); nothing needs it, it only tidies the folder.

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fvl/data/npz.hpp"
#include "fvl/data/track.hpp"

namespace fvl {

/// True when `dir` holds a store.json or a shard's metadata file.
bool is_track_store(const std::filesystem::path& dir);

/// Writes a whole store, replacing what `dir` held: the new store is built in a staging folder
/// beside `dir` and swapped in only when complete. Validates every track first.
void write_track_store(const std::filesystem::path& dir, const TrackSet& set);

/// Reads a store; errors name the file and the array or entry at fault. The flow of every video
/// is returned as stored, with the video's flow_convention (empty for older stores).
TrackSet read_track_store(const std::filesystem::path& dir);

/// The flow policy of readers that feed models (data/dataset.hpp's load_dataset): flow of a video
/// whose convention is not accepted (is_accepted_flow_convention) is an InputError naming
/// `dir`/store.json and how to regenerate it when `needs_flow`, and is dropped from its tracks
/// otherwise.
void apply_flow_convention(TrackSet& set, bool needs_flow, const std::filesystem::path& dir);

struct StoreMerge {
  std::vector<std::string> merged_files;  ///< the shard files folded in (and removed)
  std::size_t videos = 0;                 ///< videos in the merged store.json
};
/// Folds the shards' metadata files into store.json: every track is read and checked first, then
/// store.json is written atomically (videos in name order), then the shard files are removed.
/// Run it when no shard is writing. A store without shard files is left as it is.
StoreMerge merge_track_store(const std::filesystem::path& dir);

/// Adds videos to a store one at a time (the extractor's incremental writes): each call writes
/// the video's track files atomically, then the writer's metadata file atomically. A video already
/// listed is replaced only with `replace`; otherwise it is an error.
class TrackStoreWriter {
 public:
  /// Opens `dir` and the metadata file `part` names: store.json when empty, else
  /// store.<part>.json (a shard's, e.g. part "shard-0-of-4"). Videos the other metadata files
  /// list count as present (has_video) but are never rewritten by this writer.
  explicit TrackStoreWriter(std::filesystem::path dir, std::string part = "");
  bool has_video(const std::string& name) const;
  void add_video(const VideoInfo& video, const std::vector<Track>& tracks, bool replace = false);

 private:
  std::filesystem::path dir_;
  std::string part_;
  // What this writer's metadata file lists (the track entries as written, not the tracks).
  std::vector<VideoInfo> videos_;
  std::vector<nlohmann::json> tracks_;
  std::map<std::string, std::string> others_;  ///< video -> metadata file of another writer
};

/// Track file name within the store, "tracks/<video>_<id 6 digits>.npz".
std::string track_file_name(const Track& t);

/// Track <-> archive, the HEV-I keys (public for importers and tests).
NpzArchive track_to_npz(const Track& t);
Track track_from_npz(const NpzArchive& a, const std::string& where);

}  // namespace fvl

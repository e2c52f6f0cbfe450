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

#include <filesystem>
#include <string>

#include "fvl/data/npz.hpp"
#include "fvl/data/track.hpp"

namespace fvl {

/// True when `dir` holds a store.json.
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

/// Adds videos to a store one at a time (the extractor's incremental writes): each call writes
/// the video's track files atomically, then store.json atomically. A video already listed is
/// replaced only with `replace`; otherwise it is an error.
class TrackStoreWriter {
 public:
  /// Opens `dir`, reading its store.json when there is one, else starting an empty store.
  explicit TrackStoreWriter(std::filesystem::path dir);
  bool has_video(const std::string& name) const;
  void add_video(const VideoInfo& video, const std::vector<Track>& tracks, bool replace = false);
  const TrackSet& contents() const { return set_; }

 private:
  std::filesystem::path dir_;
  TrackSet set_;
};

/// Track file name within the store, "tracks/<video>_<id 6 digits>.npz".
std::string track_file_name(const Track& t);

/// Track <-> archive, the HEV-I keys (public for importers and tests).
NpzArchive track_to_npz(const Track& t);
Track track_from_npz(const NpzArchive& a, const std::string& where);

}  // namespace fvl

#include "fvl/data/store.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <type_traits>
#include <set>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"

namespace fvl {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
constexpr const char* kMetaFile = "store.json";
constexpr const char* kFormat = "fvl-track-store";
constexpr int kVersion = 1;
constexpr const char* kPartPrefix = "store.";  // store.<part>.json: one shard's metadata

fs::path part_file(const fs::path& dir, const std::string& part) {
  return part.empty() ? dir / kMetaFile : dir / (kPartPrefix + part + ".json");
}

/// The store's metadata files: store.json when present, then the parts in name order.
std::vector<fs::path> metadata_files(const fs::path& dir) {
  std::vector<fs::path> parts;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name != kMetaFile && name.starts_with(kPartPrefix) && name.ends_with(".json") && e.is_regular_file())
      parts.push_back(e.path());
  }
  std::sort(parts.begin(), parts.end());
  if (fs::is_regular_file(dir / kMetaFile)) parts.insert(parts.begin(), dir / kMetaFile);
  return parts;
}

// Empty but for fvl's lock and temporary files (core/lock.hpp, core/io.hpp), which any folder
// being written holds, and track files of a first video whose metadata a crash kept from being
// written (no metadata file lists them, so nothing reads them; the re-run rewrites them).
bool is_empty_folder(const fs::path& dir) {
  if (!fs::exists(dir)) return true;
  if (!fs::is_directory(dir)) return false;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (!name.starts_with(".fvl-") && !(name == "tracks" && e.is_directory())) return false;
  }
  return true;
}

json video_to_json(const VideoInfo& v) {
  json j = {{"name", v.name},     {"width", v.width}, {"height", v.height}, {"fps", v.fps},
            {"source", v.source}, {"split", to_string(v.split)}};
  // An unnamed (pre-convention) video stays unnamed when a store is rewritten around it.
  if (!v.flow_convention.empty()) j["flow_convention"] = v.flow_convention;
  return j;
}

json track_entry(const Track& t) {
  return {{"file", track_file_name(t)}, {"video", t.video}, {"id", t.id}, {"label", t.label},
          {"frames", t.size()}, {"flow", t.has_flow()}, {"ego", t.has_ego()}};
}

json store_json(const TrackSet& set) {
  json videos = json::array(), tracks = json::array();
  for (const auto& v : set.videos) videos.push_back(video_to_json(v));
  for (const auto& t : set.tracks) tracks.push_back(track_entry(t));
  return {{"format", kFormat}, {"version", kVersion}, {"videos", videos}, {"tracks", tracks}};
}

template <typename T>
T get(const json& j, const char* key, const std::string& where) {
  if (!j.is_object()) throw InputError(where, std::string("expected an object with key '") + key + "'");
  if (!j.contains(key)) throw InputError(where, std::string("missing key '") + key + "'");
  const json& v = j.at(key);
  if constexpr (std::is_integral_v<T>) {
    // nlohmann converts any number with a cast, which is undefined out of T's range (1e300 as an
    // int): only integers that fit are taken.
    const bool fits = v.is_number_unsigned()  ? v.get<std::uint64_t>() <= static_cast<std::uint64_t>(std::numeric_limits<T>::max())
                      : v.is_number_integer() ? v.get<std::int64_t>() >= static_cast<std::int64_t>(std::numeric_limits<T>::min()) &&
                                                    (v.get<std::int64_t>() < 0 || static_cast<std::uint64_t>(v.get<std::int64_t>()) <=
                                                                                      static_cast<std::uint64_t>(std::numeric_limits<T>::max()))
                                              : false;
    if (!fits) throw InputError(where, std::string("key '") + key + "' must be an integer" +
                                           (v.is_number() ? " in range, got " + v.dump() : ""));
    return v.get<T>();
  }
  try {
    return v.get<T>();
  } catch (const json::exception&) {
    throw InputError(where, std::string("key '") + key + "' has the wrong type");
  }
}

/// A string member or `fallback` when absent; any other type is an InputError (json::value would
/// throw nlohmann's type_error).
std::string get_string_or(const json& j, const char* key, const std::string& fallback, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) return fallback;
  if (!j.at(key).is_string()) throw InputError(where, std::string("key '") + key + "' must be a string");
  return j.at(key).get<std::string>();
}

TrackSet parse_meta(const fs::path& meta_path, std::vector<std::string>* files, std::vector<std::size_t>* expected_frames) {
  const std::string where = meta_path.string();
  json j;
  try {
    j = json::parse(read_file(meta_path));
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number such as 1e400
    throw InputError(where, std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object() || get_string_or(j, "format", "", where) != kFormat)
    throw InputError(where, "not an fvl track store (format is not 'fvl-track-store')");
  if (const int version = get<int>(j, "version", where); version != kVersion)
    throw InputError(where, "store version " + std::to_string(version) + " is not supported (expected 1)");
  TrackSet set;
  const json videos = get<json>(j, "videos", where), tracks = get<json>(j, "tracks", where);
  if (!videos.is_array() || !tracks.is_array()) throw InputError(where, "'videos' and 'tracks' must be arrays");
  for (const auto& v : videos) {
    VideoInfo info;
    info.name = get<std::string>(v, "name", where + ": videos");
    const std::string vw = where + ": video '" + info.name + "'";
    info.width = get<int>(v, "width", vw);
    info.height = get<int>(v, "height", vw);
    info.fps = get<double>(v, "fps", vw);
    info.source = get_string_or(v, "source", "", vw);
    info.split = parse_split(get_string_or(v, "split", "unassigned", vw), vw);
    info.flow_convention = get_string_or(v, "flow_convention", "", vw);
    set.videos.push_back(info);
  }
  for (const auto& t : tracks) {
    Track track;
    track.video = get<std::string>(t, "video", where + ": tracks");
    track.id = get<int>(t, "id", where + ": tracks");
    track.label = get_string_or(t, "label", "", where + ": tracks");
    // The expected length, checked against the track file on load: kept as a count, not as a
    // vector of that many frames (a listing of 10^12 frames must not allocate them).
    expected_frames->push_back(get<std::size_t>(t, "frames", where + ": tracks"));
    files->push_back(get<std::string>(t, "file", where + ": tracks"));
    set.tracks.push_back(std::move(track));
  }
  return set;
}

std::vector<double> column(const NpzArchive& a, const char* key, std::int64_t rows, std::int64_t cols, const std::string& where) {
  const auto it = a.find(key);
  if (it == a.end()) throw InputError(where, std::string("missing array '") + key + "'");
  const NpyArray& arr = it->second;
  std::int64_t expect = rows * cols;
  if (arr.shape.empty() || arr.shape[0] != rows || arr.numel() != expect)
    throw InputError(where + ":" + key, fmt::format("has {} elements in {} dimensions, expected {} rows of {}", arr.numel(), arr.shape.size(), rows, cols));
  return arr.to_doubles(where + ":" + key);
}
}  // namespace

std::string track_file_name(const Track& t) { return fmt::format("tracks/{}_{:06d}.npz", t.video, t.id); }

NpzArchive track_to_npz(const Track& t) {
  const auto n = static_cast<std::int64_t>(t.size());
  NpzArchive a;
  std::vector<std::int64_t> frames(t.frames.begin(), t.frames.end());
  a["frame_id"] = NpyArray::from_int64(frames, {n});
  std::vector<float> bbox;
  bbox.reserve(t.size() * 4);
  for (const Box& b : t.boxes) {
    bbox.push_back(static_cast<float>(b.cx));
    bbox.push_back(static_cast<float>(b.cy));
    bbox.push_back(static_cast<float>(b.w));
    bbox.push_back(static_cast<float>(b.h));
  }
  a["bbox"] = NpyArray::from_floats(bbox, {n, 4});
  if (t.has_flow()) {
    std::vector<float> flow;
    flow.reserve(t.size() * kFlowDim);
    for (const auto& f : t.flow) flow.insert(flow.end(), f.begin(), f.end());
    a["flow"] = NpyArray::from_floats(flow, {n, kFlowGrid, kFlowGrid, 2});
  }
  if (t.has_ego()) {
    std::vector<double> ego;
    ego.reserve(t.size() * 3);
    for (const Pose2& p : t.ego) {
      ego.push_back(p.yaw);
      ego.push_back(p.x);
      ego.push_back(p.z);
    }
    a["ego_motion"] = NpyArray::from_doubles(ego, {n, 3});
  }
  if (!t.interpolated.empty()) a["interpolated"] = NpyArray::from_uint8(t.interpolated, {n});
  return a;
}

Track track_from_npz(const NpzArchive& a, const std::string& where) {
  Track t;
  const auto fit = a.find("frame_id");
  if (fit == a.end()) throw InputError(where, "missing array 'frame_id'");
  const std::int64_t n = fit->second.numel();
  if (n == 0) throw InputError(where, "empty track: 'frame_id' has no frames");
  for (double f : fit->second.to_doubles(where + ":frame_id")) {
    if (f != std::floor(f)) throw InputError(where + ":frame_id", "frame ids must be integers");
    if (f < 0 || f > std::numeric_limits<int>::max())
      throw InputError(where + ":frame_id", fmt::format("frame id {} is out of range (0 to {})", f, std::numeric_limits<int>::max()));
    t.frames.push_back(static_cast<int>(f));
  }
  const auto bbox = column(a, "bbox", n, 4, where);
  for (std::int64_t i = 0; i < n; ++i) t.boxes.push_back({bbox[i * 4], bbox[i * 4 + 1], bbox[i * 4 + 2], bbox[i * 4 + 3]});
  if (a.count("flow")) {
    const auto flow = column(a, "flow", n, kFlowDim, where);
    t.flow.resize(static_cast<std::size_t>(n));
    for (std::int64_t i = 0; i < n; ++i)
      for (int k = 0; k < kFlowDim; ++k) t.flow[i][k] = static_cast<float>(flow[i * kFlowDim + k]);
  }
  if (a.count("ego_motion")) {
    const auto ego = column(a, "ego_motion", n, 3, where);
    for (std::int64_t i = 0; i < n; ++i) t.ego.push_back({ego[i * 3], ego[i * 3 + 1], ego[i * 3 + 2]});
  }
  if (a.count("interpolated")) {
    for (double v : column(a, "interpolated", n, 1, where)) {
      if (v != 0 && v != 1) throw InputError(where + ":interpolated", "flags must be 0 or 1");
      t.interpolated.push_back(static_cast<std::uint8_t>(v));
    }
  }
  return t;
}

void apply_flow_convention(TrackSet& set, bool needs_flow, const fs::path& dir) {
  std::set<std::string> legacy;
  for (const Track& t : set.tracks) {
    const VideoInfo* v = set.find_video(t.video);
    if (t.has_flow() && v && !is_accepted_flow_convention(v->flow_convention)) legacy.insert(t.video);
  }
  if (legacy.empty()) return;
  if (needs_flow) {
    const VideoInfo& v = *set.find_video(*legacy.begin());
    const std::string how =
        v.source == "simulator"
            ? "simulate it again into a new `out` (the demo redoes its stages)"
            : "extract the videos again (`replace`)";
    throw InputError(
        (dir / kMetaFile).string(),
        fmt::format("{} of its videos ('{}'{}) hold flow features written by an older fvl ({}), where O_t came "
                    "from frames t and t+1 and so saw one frame of the future; this model reads O_t, so those "
                    "features cannot be used: {}",
                    legacy.size(), *legacy.begin(), legacy.size() > 1 ? ", ..." : "",
                    v.flow_convention.empty() ? "no flow_convention recorded"
                                              : "flow_convention '" + v.flow_convention + "'",
                    how));
  }
  // Never used silently: the old features are dropped for models that do not read them.
  for (Track& t : set.tracks)
    if (legacy.count(t.video)) t.flow.clear();
}

bool is_track_store(const fs::path& dir) { return fs::is_directory(dir) && !metadata_files(dir).empty(); }

namespace {
/// The union of the stores the metadata files `metas` describe, with their tracks loaded. With
/// more than one file the videos are in name order (as one run over the sorted list writes them),
/// so a store written in shards reads like the store of one run.
TrackSet read_metadata(const fs::path& dir, const std::vector<fs::path>& metas) {
  TrackSet set;
  std::vector<std::string> files;
  std::vector<std::size_t> frames;     // per track: the frame count its metadata file lists
  std::vector<std::size_t> listed_by;  // per track: index into metas
  std::map<std::string, std::size_t> video_file;
  for (std::size_t m = 0; m < metas.size(); ++m) {
    std::vector<std::string> part_files;
    std::vector<std::size_t> part_frames;
    TrackSet part = parse_meta(metas[m], &part_files, &part_frames);
    for (const VideoInfo& v : part.videos) {
      const auto [it, fresh] = video_file.emplace(v.name, m);
      if (!fresh)
        throw InputError(metas[m].string(), fmt::format("video '{}' is also listed in {}: two shards wrote it "
                                                        "(remove it from one of them)",
                                                        v.name, metas[it->second].string()));
      set.videos.push_back(v);
    }
    for (std::size_t i = 0; i < part.tracks.size(); ++i) {
      set.tracks.push_back(std::move(part.tracks[i]));
      files.push_back(part_files[i]);
      frames.push_back(part_frames[i]);
      listed_by.push_back(m);
    }
  }
  if (metas.size() > 1) {
    std::sort(set.videos.begin(), set.videos.end(), [](const VideoInfo& a, const VideoInfo& b) { return a.name < b.name; });
    std::map<std::string, std::size_t> rank;
    for (std::size_t i = 0; i < set.videos.size(); ++i) rank[set.videos[i].name] = i;
    std::vector<std::size_t> order(set.tracks.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return rank[set.tracks[a].video] < rank[set.tracks[b].video]; });
    std::vector<Track> tracks;
    std::vector<std::string> sorted_files;
    std::vector<std::size_t> sorted_frames, sorted_listed;
    for (std::size_t i : order) {
      tracks.push_back(std::move(set.tracks[i]));
      sorted_files.push_back(files[i]);
      sorted_frames.push_back(frames[i]);
      sorted_listed.push_back(listed_by[i]);
    }
    set.tracks = std::move(tracks);
    files = std::move(sorted_files);
    frames = std::move(sorted_frames);
    listed_by = std::move(sorted_listed);
  }
  for (std::size_t i = 0; i < set.tracks.size(); ++i) {
    Track& entry = set.tracks[i];
    const fs::path& meta = metas[listed_by[i]];
    const fs::path file = dir / files[i];
    const std::string where = file.string();
    Track t = track_from_npz(read_npz(file), where);
    if (t.size() != frames[i])
      throw InputError(where, fmt::format("has {} frames but {} lists {}", t.size(), meta.filename().string(), frames[i]));
    t.video = entry.video;
    t.id = entry.id;
    t.label = entry.label;
    const VideoInfo* v = set.find_video(t.video);
    if (!v) throw InputError(meta.string(), "track file " + files[i] + " names unknown video '" + t.video + "'");
    t.width = v->width;
    t.height = v->height;
    t.fps = v->fps;
    t.validate(where);
    entry = std::move(t);
  }
  set.validate(metas.size() == 1 ? metas.front().string() : (dir / kMetaFile).string() + " and its shards");
  return set;
}
}  // namespace

TrackSet read_track_store(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "track store folder does not exist");
  const auto metas = metadata_files(dir);
  if (metas.empty()) throw InputError(dir.string(), "not a track store: no store.json (nor store.shard-*.json)");
  return read_metadata(dir, metas);
}

StoreMerge merge_track_store(const fs::path& dir) {
  const auto metas = metadata_files(dir);
  StoreMerge out;
  for (const fs::path& m : metas)
    if (m.filename() != kMetaFile) out.merged_files.push_back(m.filename().string());
  if (out.merged_files.empty()) {
    if (metas.empty()) throw InputError(dir.string(), "not a track store: no store.json (nor store.shard-*.json)");
    out.videos = read_metadata(dir, metas).videos.size();
    return out;
  }
  // Every track is read (and so checked) before store.json changes; the parts go only after.
  const TrackSet set = read_metadata(dir, metas);
  write_file_atomic(dir / kMetaFile, store_json(set).dump(1));
  for (const fs::path& m : metas)
    if (m.filename() != kMetaFile) fs::remove(m);
  out.videos = set.videos.size();
  return out;
}

void write_track_store(const fs::path& dir, const TrackSet& set) {
  set.validate("track store " + dir.string());
  if (!is_track_store(dir) && !is_empty_folder(dir))
    throw InputError(dir.string(), "exists and is not a track store; refusing to replace it");
  const fs::path parent = dir.parent_path().empty() ? fs::path(".") : dir.parent_path();
  fs::create_directories(parent);
  const std::string tag = std::to_string(::getpid());
  const fs::path staging = parent / fmt::format(".{}.staging-{}", dir.filename().string(), tag);
  const fs::path old = parent / fmt::format(".{}.old-{}", dir.filename().string(), tag);
  std::error_code ec;
  fs::remove_all(staging, ec);
  try {
    for (const auto& t : set.tracks) write_npz(staging / track_file_name(t), track_to_npz(t));
    write_file_atomic(staging / kMetaFile, store_json(set).dump(1));
  } catch (...) {
    fs::remove_all(staging, ec);
    throw;
  }
  if (fs::exists(dir)) fs::rename(dir, old);
  fs::rename(staging, dir);
  fs::remove_all(old, ec);
}

TrackStoreWriter::TrackStoreWriter(fs::path dir, std::string part) : dir_(std::move(dir)), part_(std::move(part)) {
  if (is_track_store(dir_)) {
    const fs::path own = part_file(dir_, part_);
    // Of the other shards' metadata only the video names; of this writer's, the listing (the
    // track files are not read: a writer's memory does not grow with the store).
    for (const fs::path& m : metadata_files(dir_)) {
      std::vector<std::string> files;
      std::vector<std::size_t> frames;
      const TrackSet listed = parse_meta(m, &files, &frames);
      if (m != own) {
        for (const VideoInfo& v : listed.videos) others_[v.name] = m.filename().string();
        continue;
      }
      videos_ = listed.videos;
      const json j = json::parse(read_file(m));  // parse_meta has checked it
      for (const json& t : j.at("tracks")) tracks_.push_back(t);
    }
  } else if (!is_empty_folder(dir_)) {
    throw InputError(dir_.string(), "exists and is not a track store; refusing to write into it");
  }
}

bool TrackStoreWriter::has_video(const std::string& name) const {
  return std::any_of(videos_.begin(), videos_.end(), [&](const VideoInfo& v) { return v.name == name; }) ||
         others_.count(name);
}

void TrackStoreWriter::add_video(const VideoInfo& video, const std::vector<Track>& tracks, bool replace) {
  if (has_video(video.name) && !replace) throw InputError(dir_.string(), "video '" + video.name + "' is already in the store");
  if (const auto it = others_.find(video.name); it != others_.end())
    throw InputError((dir_ / it->second).string(),
                     fmt::format("lists video '{}', which this writer ({}) would replace: replace it with the shard "
                                 "that wrote it, or merge the store's parts first",
                                 video.name, part_file(dir_, part_).filename().string()));
  TrackSet one;
  one.videos.push_back(video);
  for (Track t : tracks) {
    t.video = video.name;
    t.width = video.width;
    t.height = video.height;
    t.fps = video.fps;
    one.tracks.push_back(std::move(t));
  }
  one.validate("track store " + dir_.string());
  for (const auto& t : one.tracks) write_npz(dir_ / track_file_name(t), track_to_npz(t));

  // The listing in name order (videos; tracks by video, then id), whatever order videos finish
  // in, so parallel and resumed runs write the same metadata file.
  std::vector<VideoInfo> videos = videos_;
  std::vector<json> entries = tracks_;
  std::erase_if(videos, [&](const VideoInfo& v) { return v.name == video.name; });
  std::erase_if(entries, [&](const json& e) { return e.value("video", "") == video.name; });
  videos.push_back(video);
  for (const Track& t : one.tracks) entries.push_back(track_entry(t));
  std::sort(videos.begin(), videos.end(), [](const VideoInfo& a, const VideoInfo& b) { return a.name < b.name; });
  std::stable_sort(entries.begin(), entries.end(), [](const json& a, const json& b) {
    return std::pair(a.value("video", ""), a.value("id", 0)) < std::pair(b.value("video", ""), b.value("id", 0));
  });
  json vj = json::array();
  for (const auto& v : videos) vj.push_back(video_to_json(v));
  const json meta{{"format", kFormat}, {"version", kVersion}, {"videos", vj}, {"tracks", entries}};
  write_file_atomic(part_file(dir_, part_), meta.dump(1));
  videos_ = std::move(videos);
  tracks_ = std::move(entries);
}

}  // namespace fvl

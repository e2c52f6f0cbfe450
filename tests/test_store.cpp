// The track store: C++ round trip, numpy reads it, bad files give errors, writes are atomic.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/data/dataset.hpp"
#include "fvl/data/npz.hpp"
#include "fvl/data/store.hpp"
#include "support/test_support.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::TempDir;

TrackSet sample_set() {
  TrackSet set;
  set.videos = {{"vidA", 1280, 640, 10, "simulator", Split::Train}, {"vidB", 1242, 375, 10, "kitti", Split::Test}};
  for (int k = 0; k < 3; ++k) {
    Track t;
    t.video = k < 2 ? "vidA" : "vidB";
    t.id = 7 + k;
    t.label = "Car";
    const auto& v = *set.find_video(t.video);
    t.width = v.width;
    t.height = v.height;
    for (int f = 0; f < 12; ++f) {
      t.frames.push_back(f + (f > 5 ? 1 : 0) + 3);  // a gap after frame 8
      t.boxes.push_back({100.25 + f, 200.5 - f, 40 + 0.5 * f, 30});
      if (k != 1) {
        FlowFeature o;
        for (int i = 0; i < kFlowDim; ++i) o[i] = 0.25f * i - f;
        t.flow.push_back(o);
      }
      t.ego.push_back({0.01 * f, 1.5 * f, -0.1 * f});
    }
    set.tracks.push_back(t);
  }
  return set;
}

TEST(Npy, EncodeDecodeRoundTrip) {
  const NpyArray a = NpyArray::from_floats({1, 2, 3, 4, 5, 6}, {2, 3});
  const std::string bytes = encode_npy(a);
  EXPECT_EQ(bytes.find("'shape': (2, 3)"), 10u + std::string("{'descr': '<f4', 'fortran_order': False, ").size());
  EXPECT_EQ((bytes.size() - 24) % 64, 0u);  // header padded to 64 bytes
  const NpyArray b = decode_npy(bytes, "x");
  EXPECT_EQ(b.shape, a.shape);
  EXPECT_EQ(b.to_doubles("x"), (std::vector<double>{1, 2, 3, 4, 5, 6}));
  EXPECT_NE(encode_npy(NpyArray::from_int64({1, 2, 3}, {3})).find("(3,)"), std::string::npos);
  EXPECT_THROW(decode_npy(bytes.substr(0, bytes.size() - 4), "x"), InputError);
  EXPECT_THROW(decode_npy("not numpy", "x"), InputError);
}

TEST(Store, RoundTripInCpp) {
  TempDir tmp;
  const TrackSet set = sample_set();
  write_track_store(tmp / "store", set);
  const TrackSet back = read_track_store(tmp / "store");
  ASSERT_EQ(back.videos.size(), 2u);
  EXPECT_EQ(back.videos[1].name, "vidB");
  EXPECT_EQ(back.videos[1].width, 1242);
  EXPECT_EQ(back.videos[1].split, Split::Test);
  EXPECT_EQ(back.videos[0].source, "simulator");
  ASSERT_EQ(back.tracks.size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    const Track &a = set.tracks[k], &b = back.tracks[k];
    EXPECT_EQ(b.video, a.video);
    EXPECT_EQ(b.id, a.id);
    EXPECT_EQ(b.label, "Car");
    EXPECT_EQ(b.frames, a.frames);
    EXPECT_EQ(b.width, a.width);
    ASSERT_EQ(b.boxes.size(), a.boxes.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_NEAR(b.boxes[i].cx, a.boxes[i].cx, 1e-4);
      EXPECT_NEAR(b.boxes[i].w, a.boxes[i].w, 1e-4);
      EXPECT_DOUBLE_EQ(b.ego[i].x, a.ego[i].x);  // float64 on disk
      EXPECT_DOUBLE_EQ(b.ego[i].z, a.ego[i].z);
    }
    EXPECT_EQ(b.has_flow(), a.has_flow());
    if (a.has_flow()) {
      EXPECT_EQ(b.flow[5], a.flow[5]);
    }
  }
}

TEST(Store, NumpyReadsIt) {
  if (std::system("/usr/bin/python3 -c 'import numpy' >/dev/null 2>&1") != 0) GTEST_SKIP() << "python3-numpy not installed";
  TempDir tmp;
  write_track_store(tmp / "store", sample_set());
  const fs::path script = tmp / "check.py";
  test::write_text(script,
                   "import json, sys, numpy as np\n"
                   "root = sys.argv[1]\n"
                   "meta = json.load(open(root + '/store.json'))\n"
                   "t = meta['tracks'][0]\n"
                   "a = np.load(root + '/' + t['file'])\n"
                   "assert sorted(a.files) == ['bbox', 'ego_motion', 'flow', 'frame_id'], a.files\n"
                   "assert a['bbox'].shape == (12, 4) and a['bbox'].dtype == np.float32\n"
                   "assert a['flow'].shape == (12, 5, 5, 2)\n"
                   "assert a['frame_id'].dtype == np.int64 and a['frame_id'][6] == 10\n"
                   "assert abs(a['bbox'][2, 0] - 102.25) < 1e-4\n"
                   "assert abs(a['flow'][1, 0, 1, 1] - (0.25 * 3 - 1)) < 1e-6\n"
                   "assert abs(a['ego_motion'][4, 1] - 6.0) < 1e-12\n"
                   "b = np.load(root + '/' + meta['tracks'][1]['file'])\n"
                   "assert 'flow' not in b.files\n"
                   "print('ok')\n");
  const std::string cmd = "/usr/bin/python3 '" + script.string() + "' '" + (tmp / "store").string() + "' 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0);
}

TEST(Store, TruncatedNpzIsAnErrorNamingTheFile) {
  TempDir tmp;
  write_track_store(tmp / "store", sample_set());
  const fs::path victim = tmp / "store" / "tracks" / "vidA_000008.npz";
  const auto size = fs::file_size(victim);
  fs::resize_file(victim, size / 2);
  try {
    read_track_store(tmp / "store");
    FAIL() << "a truncated file must not load";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("vidA_000008.npz"), std::string::npos) << e.what();
  }
}

TEST(Store, BadMetadataAndMissingKeys) {
  TempDir tmp;
  test::write_text(tmp / "s1" / "store.json", "{not json");
  EXPECT_THROW(read_track_store(tmp / "s1"), InputError);
  test::write_text(tmp / "s2" / "store.json", R"({"format": "something-else", "version": 1})");
  EXPECT_THROW(read_track_store(tmp / "s2"), InputError);
  // An archive without bbox.
  write_track_store(tmp / "s3", sample_set());
  write_npz(tmp / "s3" / "tracks" / "vidB_000009.npz", {{"frame_id", NpyArray::from_int64({1, 2}, {2})}});
  try {
    read_track_store(tmp / "s3");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bbox"), std::string::npos) << e.what();
  }
}

TEST(Store, NanInAFileIsRejected) {
  TempDir tmp;
  write_track_store(tmp / "s", sample_set());
  auto a = read_npz(tmp / "s" / "tracks" / "vidA_000007.npz");
  std::vector<double> bbox = a["bbox"].to_doubles("x");
  std::vector<float> f(bbox.begin(), bbox.end());
  f[9] = std::nanf("");
  a["bbox"] = NpyArray::from_floats(f, {12, 4});
  write_npz(tmp / "s" / "tracks" / "vidA_000007.npz", a);
  try {
    read_track_store(tmp / "s");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("vidA_000007.npz"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("NaN"), std::string::npos) << e.what();
  }
}

TEST(Store, FailedWriteKeepsThePreviousStoreWhole) {
  TempDir tmp;
  const TrackSet good = sample_set();
  write_track_store(tmp / "s", good);
  TrackSet bad = good;
  bad.tracks[2].boxes[4].h = std::nan("");
  EXPECT_THROW(write_track_store(tmp / "s", bad), InputError);
  const TrackSet back = read_track_store(tmp / "s");
  EXPECT_EQ(back.tracks.size(), 3u);
  // And no staging folders are left behind.
  for (const auto& e : fs::directory_iterator(tmp.path())) EXPECT_EQ(e.path().filename(), "s");
  // A folder with other content is never replaced.
  test::write_text(tmp / "user" / "notes.txt", "mine");
  EXPECT_THROW(write_track_store(tmp / "user", good), InputError);
  EXPECT_TRUE(fs::exists(tmp / "user" / "notes.txt"));
}

TEST(Store, WriterAddsVideosIncrementally) {
  TempDir tmp;
  const TrackSet set = sample_set();
  {
    TrackStoreWriter w(tmp / "s");
    EXPECT_FALSE(w.has_video("vidA"));
    w.add_video(set.videos[0], {set.tracks[0], set.tracks[1]});
  }
  {
    TrackStoreWriter w(tmp / "s");  // reopened: sees what was committed
    EXPECT_TRUE(w.has_video("vidA"));
    EXPECT_THROW(w.add_video(set.videos[0], {set.tracks[0]}), InputError);
    w.add_video(set.videos[1], {set.tracks[2]});
  }
  const TrackSet back = read_track_store(tmp / "s");
  EXPECT_EQ(back.videos.size(), 2u);
  EXPECT_EQ(back.tracks.size(), 3u);
}

}  // namespace
}  // namespace fvl

namespace fvl {
namespace {

TEST(Store, FlowConventionAndInterpolatedFlagsRoundTrip) {
  TempDir tmp;
  TrackSet set = sample_set();
  set.tracks[0].interpolated.assign(set.tracks[0].size(), 0);
  set.tracks[0].interpolated[4] = 1;
  write_track_store(tmp / "store", set);
  const std::string meta = read_file(tmp / "store" / "store.json");
  EXPECT_NE(meta.find("\"flow_convention\": \"previous-to-current\""), std::string::npos) << meta;
  const TrackSet back = read_track_store(tmp / "store");
  for (const VideoInfo& v : back.videos) EXPECT_EQ(v.flow_convention, kFlowConvention);
  EXPECT_EQ(back.tracks[0].interpolated, set.tracks[0].interpolated);
  EXPECT_TRUE(back.tracks[1].interpolated.empty());
  // Flags other than 0 and 1, and flags of the wrong length, are refused with the file's name.
  NpzArchive a = track_to_npz(set.tracks[0]);
  a["interpolated"] = NpyArray::from_uint8(std::vector<std::uint8_t>(set.tracks[0].size(), 2), {12});
  write_npz(tmp / "bad.npz", a);
  EXPECT_THROW(track_from_npz(read_npz(tmp / "bad.npz"), "bad.npz"), InputError);
  a["interpolated"] = NpyArray::from_uint8({0, 1}, {2});
  write_npz(tmp / "short.npz", a);
  EXPECT_THROW(track_from_npz(read_npz(tmp / "short.npz"), "short.npz"), InputError);
}

// A store of the previous version: no flow_convention, its O_t from the pair (t, t+1).
fs::path write_legacy_store(const fs::path& dir) {
  TrackSet set = sample_set();
  for (VideoInfo& v : set.videos) v.flow_convention.clear();
  write_track_store(dir, set);
  const std::string meta = read_file(dir / "store.json");
  EXPECT_EQ(meta.find("flow_convention"), std::string::npos);
  return dir;
}

TEST(Store, OlderFlowIsRefusedForFlowModelsAndDroppedOtherwise) {
  TempDir tmp;
  const fs::path dir = write_legacy_store(tmp / "old");
  // As stored: the reader itself keeps everything, marked.
  const TrackSet raw = read_track_store(dir);
  EXPECT_TRUE(raw.tracks[0].has_flow());
  EXPECT_EQ(raw.videos[0].flow_convention, "");
  // For a model that reads O: a clear error naming store.json and how to regenerate.
  DatasetOptions flow;
  flow.needs_flow = true;
  try {
    load_dataset(dir, flow);
    ADD_FAILURE() << "an old store's flow was accepted";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("store.json"), std::string::npos) << m;
    EXPECT_NE(m.find("t+1"), std::string::npos) << m;
    EXPECT_NE(m.find("simulate it again"), std::string::npos) << m;  // vidA came from the simulator
  }
  // For the others: boxes and ego poses as before, the old flow gone (never mixed in silently).
  const TrackSet set = load_dataset(dir);
  ASSERT_EQ(set.tracks.size(), 3u);
  for (const Track& t : set.tracks) {
    EXPECT_FALSE(t.has_flow());
    EXPECT_TRUE(t.has_ego());
  }
  // Extending an old store keeps its old videos marked old: a mixed store is refused for flow.
  TrackStoreWriter w(dir);
  TrackSet extra = sample_set();
  VideoInfo fresh = extra.videos[0];
  fresh.name = "vidC";
  std::vector<Track> tracks{extra.tracks[0]};
  w.add_video(fresh, tracks);
  EXPECT_THROW(load_dataset(dir, flow), InputError);
  // The published HEV-I features are accepted as they are.
  TrackSet hevi = sample_set();
  for (VideoInfo& v : hevi.videos) v.flow_convention = kFlowConventionHevi;
  write_track_store(tmp / "hevi", hevi);
  EXPECT_TRUE(load_dataset(tmp / "hevi", flow).tracks[0].has_flow());
}

}  // namespace
}  // namespace fvl

// scripts/hevi_to_store.py: a tiny fake HEV-I release (numpy pickles made by python3) converted
// and read back with fvl::read_track_store, values and conventions checked; bad pickles rejected
// with the file and key named, the previous store left whole. Skipped without python3-numpy.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "fvl/core/error.hpp"
#include "fvl/data/store.hpp"
#include "support/test_support.hpp"

namespace fvl {
namespace {

namespace fs = std::filesystem;

/// A python3 that has numpy: the one on PATH, else Debian's (pyenv or a venv may shadow it).
const std::string& python_with_numpy() {
  static const std::string found = [] {
    for (const char* py : {"python3", "/usr/bin/python3"}) {
      const std::string cmd = std::string(py) + " -c 'import numpy' >/dev/null 2>&1";
      if (std::system(cmd.c_str()) == 0) return std::string(py);
    }
    return std::string();
  }();
  return found;
}

fs::path script() { return fvl::test::source_dir() / "scripts" / "hevi_to_store.py"; }

test::CommandResult run(const std::string& cmd) {
  test::CommandResult r;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return {127, "popen failed"};
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.output.append(buf, n);
  const int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128;
  return r;
}

std::string quote(const fs::path& p) {
  std::string q = "'";
  q += p.string();
  q += '\'';
  return q;
}

/// Writes the fake release: video "2018_0413_a" (train) with tracks 3 and 12, video "vidB" (val)
/// with track 7, every value a function of (track, row) that float32 holds exactly.
const char* kMakeRelease = R"PY(
import os, pickle, sys
import numpy as np
root = sys.argv[1]
for split in ("train", "val"):
    os.makedirs(os.path.join(root, split), exist_ok=True)
def track(tid, n, f0):
    i = np.arange(n, dtype=np.float64)
    return {
        "frame_id": np.arange(f0, f0 + n),
        "bbox": np.stack([100 + 10 * i + tid, 200 + i, 40 + 0.5 * i, 30 + 0.25 * i], axis=1),
        "flow": (np.arange(n * 50, dtype=np.float32).reshape(n, 5, 5, 2) / 8 + tid),
        # HEV-I [yaw, x right, z forward]: turning left while driving forward, drifting right.
        "ego_motion": np.stack([0.0625 * i, 0.5 * i, 2.0 * i], axis=1),
        "unused_key": np.zeros(3),
    }
with open(os.path.join(root, "train", "2018_0413_a_3.pkl"), "wb") as f:
    pickle.dump(track(3, 4, 5), f)
with open(os.path.join(root, "train", "2018_0413_a_12.pkl"), "wb") as f:
    pickle.dump(track(12, 3, 20), f, protocol=2)
with open(os.path.join(root, "val", "vidB_7.pkl"), "wb") as f:
    t = track(7, 2, 0)
    t["flow"] = t["flow"].reshape(2, 50)  # the flattened layout is accepted too
    pickle.dump(t, f)
with open(os.path.join(root, "val", "notes.txt"), "w") as f:
    f.write("not a track")
)PY";

class HeviImport : public ::testing::Test {
 protected:
  void SetUp() override {
    py_ = python_with_numpy();
    if (py_.empty()) GTEST_SKIP() << "no python3 with numpy (python3-numpy)";
    test::write_text(tmp_ / "make_release.py", kMakeRelease);
    const auto r = run(py_ + " " + quote(tmp_ / "make_release.py") + " " + quote(release()));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  fs::path release() const { return tmp_ / "hevi"; }
  test::CommandResult convert(const std::string& extra = "") const {
    return run(py_ + " " + quote(script()) + " " + quote(release()) + " " + quote(store()) + " " + extra);
  }
  fs::path store() const { return tmp_ / "store"; }

  std::string py_;
  test::TempDir tmp_{"hevi"};
};

const Track& find_track(const TrackSet& set, const std::string& video, int id) {
  for (const auto& t : set.tracks)
    if (t.video == video && t.id == id) return t;
  throw std::runtime_error("no track " + video + "/" + std::to_string(id));
}

TEST_F(HeviImport, ConvertsAndReadsBack) {
  const auto r = convert();
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const TrackSet set = read_track_store(store());

  ASSERT_EQ(set.videos.size(), 2u);
  const VideoInfo* a = set.find_video("2018_0413_a");
  const VideoInfo* b = set.find_video("vidB");
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->split, Split::Train);
  EXPECT_EQ(b->split, Split::Test);
  for (const VideoInfo* v : {a, b}) {
    EXPECT_EQ(v->width, 1280);
    EXPECT_EQ(v->height, 640);
    EXPECT_DOUBLE_EQ(v->fps, 10);
    EXPECT_EQ(v->source, "hevi");
  }

  ASSERT_EQ(set.tracks.size(), 3u);
  const Track& t3 = find_track(set, "2018_0413_a", 3);
  EXPECT_EQ(t3.frames, (std::vector<int>{5, 6, 7, 8}));
  EXPECT_EQ(t3.width, 1280);
  EXPECT_EQ(t3.height, 640);
  ASSERT_EQ(t3.boxes.size(), 4u);
  // Row 2: [100 + 20 + 3, 202, 41, 30.5], [cx, cy, w, h] as in HEV-I.
  EXPECT_EQ(t3.boxes[2], (Box{123, 202, 41, 30.5}));
  ASSERT_TRUE(t3.has_flow());
  // flow[i] = arange(50) / 8 + tid, row-major over (5, 5, 2): row 1, cell (0, 1), v is element 53.
  EXPECT_FLOAT_EQ(t3.flow[1][3], 53 / 8.0f + 3);
  EXPECT_FLOAT_EQ(t3.flow[0][0], 3);
  ASSERT_TRUE(t3.has_ego());
  // HEV-I [yaw, x right, z forward] = [0.125, 1, 4] at row 2 -> fvl [yaw, x forward, z right].
  EXPECT_DOUBLE_EQ(t3.ego[2].yaw, 0.125);
  EXPECT_DOUBLE_EQ(t3.ego[2].x, 4);
  EXPECT_DOUBLE_EQ(t3.ego[2].z, 1);
  // The camera moved forward (+x in fvl) and right (+z), yawing left (positive) as in HEV-I.
  EXPECT_GT(t3.ego.back().x, t3.ego.front().x);
  EXPECT_GT(t3.ego.back().z, t3.ego.front().z);
  EXPECT_GT(t3.ego.back().yaw, 0);

  const Track& t12 = find_track(set, "2018_0413_a", 12);  // a protocol-2 pickle
  EXPECT_EQ(t12.frames, (std::vector<int>{20, 21, 22}));
  EXPECT_EQ(t12.boxes[0], (Box{112, 200, 40, 30}));

  const Track& t7 = find_track(set, "vidB", 7);  // flattened (N, 50) flow
  EXPECT_EQ(t7.frames, (std::vector<int>{0, 1}));
  EXPECT_FLOAT_EQ(t7.flow[1][49], 99 / 8.0f + 7);
  EXPECT_EQ(set.subset(Split::Test).tracks.size(), 1u);
}

TEST_F(HeviImport, RefusesToOverwriteWithoutReplace) {
  ASSERT_EQ(convert().exit_code, 0);
  auto r = convert();
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("--replace"), std::string::npos) << r.output;
  r = convert("--replace");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_track_store(store()).tracks.size(), 3u);
}

TEST_F(HeviImport, BadPickleNamesFileAndKeyAndKeepsTheStore) {
  ASSERT_EQ(convert().exit_code, 0);
  // One bad track per case, all made by one python run (numpy is slow to start).
  struct Case {
    const char* python;  // modifies `t`, a valid track dict
    const char* message;
  } cases[] = {
      {"t['bbox'][1, 0] = np.nan", "vidC_1.pkl:bbox: row 1 (frame 1) has a NaN or infinity"},
      {"t['bbox'][2, 3] = 0", "vidC_1.pkl:bbox: row 2 (frame 2): box [cx, cy, w, h] = [10.0, 20.0, 5.0, 0.0] has a non-positive size"},
      {"t['frame_id'] = np.array([0, 2, 2])", "vidC_1.pkl:frame_id: row 2: frame 2 after 2"},
      {"t['flow'] = t['flow'][:2]", "vidC_1.pkl:flow: shape (2, 5, 5, 2), expected (3, 5, 5, 2)"},
      {"del t['bbox']", "vidC_1.pkl: missing key 'bbox'"},
      {"import os\n    class E:\n        def __reduce__(self): return (os.system, ('true',))\n    t = {'frame_id': E()}",
       "vidC_1.pkl: not a readable HEV-I pickle: refusing to load"},
  };
  std::string code = R"PY(
import pickle, sys
import numpy as np
def base():
    return {"frame_id": np.arange(3), "bbox": np.array([[10.0, 20, 5, 6]] * 3),
            "flow": np.zeros((3, 5, 5, 2), np.float32), "ego_motion": np.zeros((3, 3))}
)PY";
  const std::size_t n = std::size(cases);
  for (std::size_t k = 0; k < n; ++k) {
    code += "def case" + std::to_string(k) + "():\n    t = base()\n    " + cases[k].python + "\n    return t\n";
    code += "with open(sys.argv[1] + '/bad" + std::to_string(k) + ".pkl', 'wb') as f:\n    pickle.dump(case" +
            std::to_string(k) + "(), f)\n";
  }
  test::write_text(tmp_ / "bad.py", code);
  fs::create_directories(tmp_ / "bad");
  const auto made = run(py_ + " " + quote(tmp_ / "bad.py") + " " + quote(tmp_ / "bad"));
  ASSERT_EQ(made.exit_code, 0) << made.output;
  for (std::size_t k = 0; k < n; ++k) {
    SCOPED_TRACE(cases[k].message);
    fs::copy_file(tmp_ / "bad" / ("bad" + std::to_string(k) + ".pkl"), release() / "val" / "vidC_1.pkl",
                  fs::copy_options::overwrite_existing);
    const auto r = convert("--replace");
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find(cases[k].message), std::string::npos) << r.output;
    // The previous store is whole and nothing is left beside it.
    EXPECT_EQ(read_track_store(store()).tracks.size(), 3u);
    std::size_t hidden = 0;
    for (const auto& e : fs::directory_iterator(tmp_.path())) hidden += e.path().filename().string()[0] == '.';
    EXPECT_EQ(hidden, 0u);
  }
}

TEST_F(HeviImport, SplitsAreByVideo) {
  fs::copy_file(release() / "train" / "2018_0413_a_3.pkl", release() / "val" / "2018_0413_a_4.pkl");
  const auto r = convert();
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("video '2018_0413_a' is in both splits"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(store()));
}

}  // namespace
}  // namespace fvl

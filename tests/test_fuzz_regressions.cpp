// Regression cases of the fuzz targets (fuzz/, make fuzz): every input under tests/data/fuzz/<target>/
// once crashed a parser, tripped a sanitizer or made it allocate without bound. Each is run
// through the same parser as its fuzz target and must now be refused with an InputError that
// names the file, never a crash or another exception. The same tests run under make asan.
// Checkpoints have no libFuzzer target (libtorch's headers do not build with clang 14 in C++20):
// the mutation tests at the end cover fvl's checkpoint layer instead.
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <map>
#include <string>

#include "fvl/core/io.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/data/kitti.hpp"
#include "fvl/data/npz.hpp"
#include "fvl/data/store.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "../fuzz/store_tracks.hpp"
#include "support/test_support.hpp"

namespace fs = std::filesystem;
using fvl::test::input_error;
using fvl::test::TempDir;

namespace {

/// The file a target's input is written to (as in fuzz/fuzz_<target>.cpp) and what reads it.
struct Target {
  std::string file;
  std::function<void(const fs::path&)> parse;
};


const std::map<std::string, Target>& targets() {
  namespace p = fvl::perception;
  static const std::map<std::string, Target> t = {
      {"kitti_labels", {"label_02/0000.txt", [](const fs::path& f) { fvl::kitti::read_labels(f); }}},
      {"kitti_calib", {"calib.txt", [](const fs::path& f) { fvl::kitti::read_calib(f).camera(1242, 375); }}},
      {"kitti_oxts", {"oxts.txt", [](const fs::path& f) { fvl::kitti::oxts_to_poses(fvl::kitti::read_oxts(f)); }}},
      {"detections", {"det.txt", [](const fs::path& f) { fvl::read_detections(f); }}},
      {"pose_file", {"poses.txt", [](const fs::path& f) { p::ground_poses(p::read_pose_file(f), 0.05); }}},
      {"ground_pose", {"ego_poses.txt", [](const fs::path& f) { p::rebase_on_first(p::read_ground_pose_file(f)); }}},
      {"can_csv", {"can.csv",
                   [](const fs::path& f) {
                     const auto r = p::read_can_csv(f);
                     p::integrate_can(r, {r.front().time, r.back().time + 1});
                   }}},
      {"camera_json", {"camera.json", [](const fs::path& f) { p::read_camera(f, 1242, 375); }}},
      {"npz", {"track.npz",
               [](const fs::path& f) {
                 fvl::Track t = fvl::track_from_npz(fvl::read_npz(f), f.string());
                 t.video = "v";
                 t.width = 1242;
                 t.height = 375;
                 t.validate(f.string());
               }}},
      {"store", {"store/store.json",
                 [](const fs::path& f) {
                   fvl::fuzz::write_store_tracks(f.parent_path());
                   fvl::read_track_store(f.parent_path());
                 }}},
      {"flo", {"flow.flo", [](const fs::path& f) { fvl::read_flo(f); }}},
  };
  return t;
}

TEST(FuzzRegressions, EveryCommittedInputIsAnInputErrorNamingTheFile) {
  const fs::path root = fvl::test::source_dir() / "tests/data/fuzz";
  ASSERT_TRUE(fs::is_directory(root)) << root;
  int cases = 0;
  for (const auto& folder : fs::directory_iterator(root)) {
    const std::string name = folder.path().filename().string();
    const auto it = targets().find(name);
    ASSERT_NE(it, targets().end()) << "tests/data/fuzz/" << name << " is not a fuzz target's name";
    for (const auto& input : fs::directory_iterator(folder.path())) {
      SCOPED_TRACE(input.path().string());
      TempDir dir("fvl-fuzz-regression");
      const fs::path file = dir / it->second.file;
      fs::create_directories(file.parent_path());
      fs::copy_file(input.path(), file);
      const std::string error = input_error([&] { it->second.parse(file); });
      EXPECT_FALSE(error.empty()) << "accepted";
      EXPECT_EQ(error.rfind("not an InputError", 0), std::string::npos) << error;
      // Errors name the file; a store's errors may name a track file of its folder instead.
      EXPECT_NE(error.find((name == "store" ? file.parent_path() : file).string()), std::string::npos) << error;
      ++cases;
    }
  }
  EXPECT_GT(cases, 0);
}

// Claims in headers that the file cannot back: found by reading the parsers while writing the
// fuzz targets (the fuzzers did not reach them in their runs), generated here.

std::string npy_with_shape(const std::string& shape) {
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': " + shape + ", }";
  header += std::string((64 - (10 + header.size() + 1) % 64) % 64, ' ') + "\n";
  std::string out = "\x93NUMPY";
  out += '\x01';
  out += '\x00';
  out += static_cast<char>(header.size() & 0xff);
  out += static_cast<char>(header.size() >> 8);
  return out + header + std::string(16, '\0');
}

TEST(FuzzRegressions, NpyShapesBeyondTheDataAreRefusedBeforeAllocating) {
  for (const std::string shape : {"(1000000000000, 4)", "(1099511627776, 1099511627776)",
                                  "(999999999999999999999999999999,)", "(4611686018427387904, 4)"}) {
    SCOPED_TRACE(shape);
    const std::string e = input_error([&] { fvl::decode_npy(npy_with_shape(shape), "t.npz:bbox.npy"); });
    EXPECT_EQ(e.rfind("t.npz:bbox.npy: ", 0), 0u) << e;
  }
  EXPECT_EQ(input_error([&] { fvl::decode_npy(npy_with_shape("(2, 2)"), "t.npz:bbox.npy"); }), "");
}

TEST(FuzzRegressions, StoreListingClaimsAreCheckedNotAllocated) {
  TempDir dir("fvl-fuzz-store");
  fvl::fuzz::write_store_tracks(dir.path());
  const std::string track1 = R"({"file": "tracks/0000_000001.npz", "video": "0000", "id": 1, "frames": )";
  auto store = [&](const std::string& width, const std::string& frames) {
    fvl::test::write_text(dir / "store.json",
                          R"({"format": "fvl-track-store", "version": 1, "videos": [{"name": "0000", "width": )" + width +
                              R"(, "height": 375, "fps": 10, "split": "train"}], "tracks": [)" + track1 + frames + "}]}");
    return input_error([&] { fvl::read_track_store(dir.path()); });
  };
  EXPECT_EQ(store("1242", "4"), "");
  EXPECT_NE(store("1242", "1000000000000").find("has 4 frames but store.json lists 1000000000000"), std::string::npos);
  EXPECT_NE(store("1e300", "4").find("key 'width' must be an integer"), std::string::npos);
  EXPECT_NE(store("1242.5", "4").find("key 'width' must be an integer"), std::string::npos);
  EXPECT_NE(store("4294967296", "4").find("key 'width' must be an integer"), std::string::npos);
  EXPECT_NE(store("\"1242\"", "4").find("key 'width' must be an integer"), std::string::npos);
}

TEST(FuzzRegressions, NumbersBeyondIntAreErrorsNotUndefinedCasts) {
  TempDir dir("fvl-fuzz-ints");
  const fs::path labels = dir / "0000.txt", poses = dir / "ego_poses.txt", camera = dir / "camera.json";
  fvl::test::write_text(labels, "1e300 0 Car 0 0 0 10 10 20 20 1 1 1 0 0 10 0\n");
  EXPECT_NE(input_error([&] { fvl::kitti::read_labels(labels); }).find("0000.txt:1: field 'frame': expected an integer"), std::string::npos);
  fvl::test::write_text(poses, "9223372036854775807 0 0 0\n1e300 0 0 0\n");
  EXPECT_NE(input_error([&] { fvl::perception::read_ground_pose_file(poses); }).find("ego_poses.txt:1: frame"), std::string::npos);
  fvl::test::write_text(camera, R"({"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 1e300, "height": 375})");
  EXPECT_NE(input_error([&] { fvl::perception::read_camera(camera, 0, 0); }).find("camera.json:width: must be a whole number"),
            std::string::npos);
}

TEST(FuzzRegressions, FloSizesThatWrapAroundAreRefused) {
  TempDir dir("fvl-fuzz-flo");
  // 2^31 - 1 by 2^30 + 1: w * h * 8 wraps around 2^64; the reader bounds the size first.
  std::string bytes = "PIEH";
  const std::int32_t w = 2147483647, h = 1073741825;
  bytes.append(reinterpret_cast<const char*>(&w), 4).append(reinterpret_cast<const char*>(&h), 4);
  bytes += std::string(64, '\0');
  fvl::test::write_text(dir / "f.flo", bytes);
  EXPECT_NE(input_error([&] { fvl::read_flo(dir / "f.flo"); }).find("f.flo"), std::string::npos);
}

// fvl's checkpoint layer against corrupt files: headers with keys of the wrong type (nlohmann's
// type_error escaped before), and the shipped checkpoint cut short or with bytes flipped, which
// must each load or be an InputError naming the file.
TEST(FuzzRegressions, CheckpointHeadersOfTheWrongTypesAreInputErrors) {
  TempDir dir("fvl-fuzz-ckpt");
  const fs::path file = dir / "best.pt";
  for (const std::string header :
       {R"({"format": 5, "version": 1})", R"({"format": "fvl-checkpoint", "version": "1"})",
        R"({"format": "fvl-checkpoint", "version": 1, "model": {"kind": 3}, "payload_bytes": "x"})",
        R"({"format": "fvl-checkpoint", "version": 1, "payload_bytes": 0, "payload_fnv1a64": 7})", R"([1, 2])"}) {
    SCOPED_TRACE(header);
    fvl::test::write_text(file, "fvl-checkpoint\n" + header + "\n");
    for (const std::string& e : {input_error([&] { fvl::checkpoint_model(fvl::read_checkpoint_header(file), file); }),
                                 input_error([&] { fvl::read_checkpoint(file); })}) {
      EXPECT_FALSE(e.empty());
      EXPECT_EQ(e.rfind(file.string() + ":", 0), 0u) << e;
    }
  }
}

// A header's model of a bad box input (its key of the wrong type, an unknown name) names the file
// and the key.
TEST(FuzzRegressions, CheckpointModelsOfABadBoxInputAreInputErrors) {
  const fs::path file = "best.pt";
  for (const char* box_input : {"7", R"("speed")", "null", "[]"}) {
    SCOPED_TRACE(box_input);
    const auto header = nlohmann::json::parse(
        std::string(R"({"model": {"kind": "rnn_ed", "variant": "x", "hidden": 8, "past": 4, "future": 3, "box_input": )") +
        box_input + "}}");
    const std::string e = input_error([&] { fvl::checkpoint_model(header, file); });
    EXPECT_EQ(e.rfind("best.pt", 0), 0u) << e;
    EXPECT_NE(e.find("box_input"), std::string::npos) << e;
  }
}

TEST(FuzzRegressions, CorruptCopiesOfAShippedCheckpointLoadOrAreInputErrors) {
  const fs::path shipped = fvl::test::source_dir() / "models/kitti/rnn-ed-x.pt";
  ASSERT_TRUE(fs::exists(shipped)) << shipped;
  const std::string bytes = fvl::read_file(shipped);
  TempDir dir("fvl-fuzz-ckpt");
  const fs::path file = dir / "best.pt";
  int refused = 0, tried = 0;
  auto check = [&](const std::string& corrupt, const std::string& what) {
    SCOPED_TRACE(what);
    fvl::write_file_atomic(file, corrupt);
    const std::string e = input_error([&] { fvl::load_model(file); });
    EXPECT_EQ(e.rfind("not an InputError", 0), std::string::npos) << e;
    if (!e.empty()) {
      EXPECT_EQ(e.rfind(file.string(), 0), 0u) << e;
      ++refused;
    }
    ++tried;
  };
  // Cut short anywhere: the header, a tensor, the zip's central directory at the end.
  for (std::size_t len : {0ul, 3ul, 4ul, 100ul, bytes.size() / 3, bytes.size() / 2, bytes.size() - 100, bytes.size() - 22,
                          bytes.size() - 1})
    check(bytes.substr(0, len), "first " + std::to_string(len) + " bytes");
  // Bytes flipped in the central directory and end record (sizes, offsets, names) and in the data.
  for (std::size_t back = 1; back <= 2200; back += 37) {
    std::string c = bytes;
    c[c.size() - back] = static_cast<char>(c[c.size() - back] ^ 0x5a);
    check(c, "byte " + std::to_string(c.size() - back) + " flipped");
  }
  for (std::size_t at : {40ul, 200ul, bytes.size() / 2}) {
    std::string c = bytes;
    c[at] = static_cast<char>(c[at] ^ 0xff);
    check(c, "byte " + std::to_string(at) + " flipped");
  }
  EXPECT_GT(refused, tried / 2);  // most corruptions are caught (a flipped unused byte may load)
}

}  // namespace

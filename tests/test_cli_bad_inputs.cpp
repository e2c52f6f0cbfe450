// Bad input at the command line, every subcommand: a missing file, a folder where a file is
// expected (and the other way), an empty folder of frames, frames of mixed sizes, detections of
// frames that do not exist, a checkpoint of another model kind or of another fvl version, zero or
// negative sizes, --past 1. Each must fail with exit status 2 and an error that names the file or
// the option. One row per case: a new subcommand adds its rows here.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <regex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "fvl/core/setting.hpp"
#include "fvl/data/store.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::TempDir;

struct BadInput {
  const char* command;  ///< arguments after `fvl`; {NAME} is a fixture's path (Fixtures below)
  const char* word;     ///< the error must contain it (case-insensitive): the file or option at fault
  int status = 2;
};

// The table. {OUT} is a fresh output folder per row.
const BadInput kCases[] = {
    // simulate
    {"simulate --videos 0 --out {OUT}", "--videos"},
    {"simulate --videos -3 --out {OUT}", "--videos"},
    {"simulate --videos 2 --width 0 --out {OUT}", "width"},
    {"simulate --videos 2 --height -5 --out {OUT}", "height"},
    {"simulate --videos 2 --min-seconds 0 --out {OUT}", "seconds"},
    {"simulate --videos 2 --camera {MISSING} --out {OUT}", "{MISSING}"},
    {"simulate --videos 2 --camera {EMPTY} --out {OUT}", "{EMPTY}"},
    {"simulate --videos 2 --config {BADJSON} --out {OUT}", "{BADJSON}"},
    {"simulate --videos 2 --config {MISSING} --out {OUT}", "{MISSING}"},
    {"simulate --videos 2 --out {FILE}", "{FILE}"},
    {"simulate --videos 2 --shard 3/2 --out {OUT}", "shard"},
    {"simulate --videos 2 --jpeg 101 --out {OUT}", "--jpeg"},
    {"simulate --videos 2 --jpeg 0 --out {OUT}", "--jpeg"},
    // extract
    {"extract --frames {MISSING} --detections {DET} --out {OUT}", "{MISSING}"},
    {"extract --frames {FILE} --detections {DET} --out {OUT}", "{FILE}"},
    {"extract --frames {EMPTY} --detections {DET} --out {OUT}", "{EMPTY}"},
    {"extract --frames {MIXED} --detections {DET} --out {OUT}", "{MIXED}"},
    {"extract --frames {FRAMES} --detections {DET_OUTSIDE} --out {OUT}", "{DET_OUTSIDE}"},
    {"extract --frames {FRAMES} --detections {EMPTY} --out {OUT}", "{EMPTY}"},
    {"extract --frames {FRAMES} --detections {MISSING} --out {OUT}", "{MISSING}"},
    {"extract --frames {FRAMES} --detections {GARBAGE} --out {OUT}", "{GARBAGE}"},
    {"extract --frames {FRAMES} --detections {DET} --camera {MISSING} --out {OUT}", "{MISSING}"},
    {"extract --frames {FRAMES} --detections {DET} --odometry {GARBAGE} --out {OUT}", "{GARBAGE}"},
    {"extract --frames {FRAMES} --detections {DET} --out {FILE}", "{FILE}"},
    {"extract --videos {EMPTY} --out {OUT}", "{EMPTY}"},
    {"extract --videos {MISSING} --out {OUT}", "{MISSING}"},
    {"extract --video {MISSING_MP4} --detections {DET} --out {OUT}", "{MISSING_MP4}"},
    // detect
    {"detect --frames {EMPTY} --out {OUT}/d.txt", "{EMPTY}"},
    {"detect --frames {MISSING} --out {OUT}/d.txt", "{MISSING}"},
    {"detect --video {MISSING_MP4} --out {OUT}/d.txt", "{MISSING_MP4}"},
    {"detect --video {GARBAGE_MP4} --out {OUT}/d.txt", "{GARBAGE_MP4}"},
    {"detect --frames {FRAMES} --model {MISSING} --out {OUT}/d.txt", "{MISSING}"},
    {"detect --frames {FRAMES} --model {GARBAGE} --out {OUT}/d.txt", "{GARBAGE}"},
    // train
    {"train --data {MISSING} --model x --out {OUT}", "{MISSING}"},
    {"train --data {FILE} --model x --out {OUT}", "{FILE}"},
    {"train --data {EMPTY} --model x --out {OUT}", "{EMPTY}"},
    {"train --data {STORE} --model nope --out {OUT}", "nope"},
    {"train --data {STORE} --model x --past 1 --out {OUT}", "--past"},
    {"train --data {STORE} --model x --past 0 --out {OUT}", "--past"},
    {"train --data {STORE} --model x --future 0 --out {OUT}", "--future"},
    {"train --data {STORE} --model x --future -2 --out {OUT}", "--future"},
    {"train --data {STORE} --model x --hidden 0 --out {OUT}", "--hidden"},
    {"train --data {STORE} --model x --batch 0 --out {OUT}", "--batch"},
    {"train --data {STORE} --model x --epochs 0 --out {OUT}", "--epochs"},
    {"train --data {STORE} --model x --lr -1 --out {OUT}", "--lr"},
    {"train --data {STORE} --model x --stride 0 --out {OUT}", "--stride"},
    {"train --data {STORE} --model x --precision fp16 --out {OUT}", "--precision"},
    {"train --data {STORE} --model x --hidden 8 --init {CONV1D} --out {OUT}", "{CONV1D}"},
    {"train --data {STORE} --model x --init {NEWER} --out {OUT}", "version 99"},
    {"train --data {STORE} --model x --init {GARBAGE} --out {OUT}", "{GARBAGE}"},
    {"train --data {STORE} --model x --init {MISSING} --out {OUT}", "{MISSING}"},
    {"train --data {STORE} --model xe --out {OUT}", "ego"},
    {"train --data {EMPTY} --tracks {BADTRACKS} --model x --out {OUT}", "{BADTRACKS}/0000.txt:2"},
    {"train --resume --out {EMPTY}", "{EMPTY}"},
    {"train --data {STORE} --model x --out {FILE}", "{FILE}"},
    // eval
    {"eval --data {MISSING}", "{MISSING}"},
    {"eval --data {FILE}", "{FILE}"},
    {"eval --data {STORE} --models nope", "nope"},
    {"eval --data {STORE} --past 1", "--past"},
    {"eval --data {STORE} --future 0", "--future"},
    {"eval --data {STORE} --models x", "--checkpoint"},
    {"eval --data {STORE} --models x --checkpoints {MISSING}", "{MISSING}"},
    {"eval --data {STORE} --models x --checkpoint x={CONV1D}", "{CONV1D}"},
    {"eval --data {STORE} --models x --checkpoint x={NEWER}", "version 99"},
    {"eval --data {STORE} --models x --checkpoint x={GARBAGE}", "{GARBAGE}"},
    {"eval --data {STORE} --split sideways", "--split"},
    {"eval --data {STORE} --point middle", "--point"},
    {"eval --data {STORE} --tracks {TRACKS}", "--tracks"},
    {"eval --data {STORE} --oxts {EMPTY}", "--oxts"},
    {"eval --data {EMPTY} --tracks {MISSING}", "{MISSING}"},
    {"eval --data {EMPTY} --tracks {EMPTY}", "{EMPTY}"},
    {"eval --data {EMPTY} --tracks {BADTRACKS}", "{BADTRACKS}/0000.txt:2"},
    {"eval --data {EMPTY} --tracks {TRACKS} --oxts {FILE}", "{FILE}"},
    {"eval --data {EMPTY} --tracks {TRACKS} --oxts {EMPTY}", "{EMPTY}"},
    {"eval --data {STORE} --precision half", "--precision"},
    // predict
    {"predict --frames {MISSING} --detections {DET} --model linear --out {OUT}", "{MISSING}"},
    {"predict --frames {EMPTY} --detections {DET} --model linear --out {OUT}", "{EMPTY}"},
    {"predict --frames {MIXED} --detections {DET} --model linear --out {OUT}", "{MIXED}"},
    {"predict --frames {FRAMES} --detections {DET_OUTSIDE} --model linear --out {OUT}", "{DET_OUTSIDE}"},
    {"predict --frames {FRAMES} --detections {MISSING} --model linear --out {OUT}", "{MISSING}"},
    {"predict --frames {FRAMES} --detections {DET} --model {NEWER} --out {OUT}", "version 99"},
    {"predict --frames {FRAMES} --detections {DET} --model {GARBAGE} --out {OUT}", "{GARBAGE}"},
    {"predict --frames {FRAMES} --detections {DET} --model {MISSING} --out {OUT}", "{MISSING}"},
    {"predict --frames {FRAMES} --detections {DET} --model linear --png-every 0 --out {OUT}", "--png-every"},
    {"predict --frames {FRAMES} --detections {DET} --model linear --precision int8 --out {OUT}", "--precision"},
    {"predict --store {MISSING} --model linear --out {OUT}", "{MISSING}"},
    {"predict --frames {FRAMES} --store {STORE} --poses {FILE} --model linear --out {OUT}", "--store: the store holds the tracks and ego "
                                                                         "poses: give no --detections or --poses"},
    {"predict --frames {FRAMES} --poses {FILE} --model linear --out {OUT}", "--poses: needs --detections (or --store)"},
    {"predict --frames {FRAMES} --detections {DET} --model {XOE} --ego planned --out {OUT}", "--ego planned: needs the drive's recorded future poses"},
    {"predict --frames {FRAMES} --detections {DET} --model linear --out {FILE}", "{FILE}"},
    // checkpoint
    {"checkpoint {MISSING}", "{MISSING}"},
    {"checkpoint {EMPTY}", "{EMPTY}"},
    {"checkpoint {GARBAGE}", "{GARBAGE}"},
    {"checkpoint {NEWER}", "version 99"},
    {"checkpoint {CONV1D} --convert {EMPTY}", "{EMPTY}"},
    // stats, store, track-eval, perception-eval
    {"stats --data {MISSING} --out {OUT}", "{MISSING}"},
    {"stats --data {FILE} --out {OUT}", "{FILE}"},
    {"stats --data {STORE} --past 0 --out {OUT}", "--past"},
    {"stats --data {EMPTY} --tracks {BADTRACKS} --out {OUT}", "{BADTRACKS}/0000.txt:2"},
    {"store merge {MISSING}", "{MISSING}"},
    {"store merge {EMPTY}", "{EMPTY}"},
    {"track-eval --kitti {MISSING}", "{MISSING}"},
    {"track-eval --kitti {EMPTY}", "{EMPTY}"},
    {"perception-eval --videos {MISSING}", "{MISSING}"},
    {"perception-eval --videos {EMPTY}", "{EMPTY}"},
    // vo, the ego-motion predictor
    {"vo --frames {MISSING} --camera {CALIB} --out {OUT}/poses.txt", "{MISSING}"},
    {"vo --frames {EMPTY} --camera {CALIB} --out {OUT}/poses.txt", "{EMPTY}"},
    {"vo --frames {MIXED} --camera {CALIB} --out {OUT}/poses.txt", "{MIXED}"},
    {"vo --frames {FRAMES} --camera {MISSING} --out {OUT}/poses.txt", "{MISSING}"},
    {"vo --frames {FRAMES} --camera {GARBAGE} --out {OUT}/poses.txt", "{GARBAGE}"},
    {"vo --frames {FRAMES} --camera {CALIB} --method sideways --out {OUT}/poses.txt", "sideways"},
    {"vo --frames {FRAMES} --camera {CALIB} --camera-height 0 --out {OUT}/poses.txt", "--camera-height"},
    {"train --data {STORE} --model ego --past 1 --out {OUT}", "--past"},
    {"eval --data {STORE} --models linear --ego predicted", "--ego-model"},
    {"eval --data {STORE} --models linear --ego sideways", "sideways"},
    {"eval --data {STORE} --models linear --ego predicted --ego-model {CONV1D}", "{CONV1D}"},
    // demo, bench, the command line itself
    {"demo --out {FILE}", "{FILE}"},
    {"demo --videos 0 --out {OUT}", "--videos"},
    {"demo --precision fp16 --out {OUT}", "--precision"},
    {"demo --train-jobs -1 --out {OUT}", "--train-jobs"},
    {"bench train --hidden 0", "--hidden"},
    {"bench extract --frames 0", "--frames"},
    {"nosuchcommand", "nosuchcommand"},
    {"train --data {STORE} --model x --no-such-option --out {OUT}", "--no-such-option"},
};

class Fixtures {
 public:
  Fixtures() : dir_("fvl-bad-inputs") {
    const fs::path d = dir_.path();
    add("MISSING", d / "no-such-file");
    add("MISSING_MP4", d / "no-such-video.mp4");
    fs::create_directories(d / "empty");
    add("EMPTY", d / "empty");
    test::write_text(d / "file.txt", "a file, not a folder\n");
    add("FILE", d / "file.txt");
    test::write_text(d / "bad.json", "{\"videos\": 3,,}\n");
    add("BADJSON", d / "bad.json");
    test::write_text(d / "garbage.bin", std::string("\x89PK\x03\x04 not what it seems \x00\xff\x13", 27));
    add("GARBAGE", d / "garbage.bin");
    test::write_text(d / "garbage.mp4", "not a video\n");
    add("GARBAGE_MP4", d / "garbage.mp4");
    // Three 64 x 48 frames, and a folder whose second frame is of another size.
    fs::create_directories(d / "frames");
    fs::create_directories(d / "mixed");
    for (int i = 1; i <= 3; ++i)
      cv::imwrite((d / "frames" / fmt(i)).string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(40 * i, 90, 160)));
    add("FRAMES", d / "frames");
    cv::imwrite((d / "mixed" / fmt(1)).string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(10, 20, 30)));
    cv::imwrite((d / "mixed" / fmt(2)).string(), cv::Mat(50, 64, CV_8UC3, cv::Scalar(10, 20, 30)));
    add("MIXED", d / "mixed");
    test::write_text(d / "det.txt", "1,-1,10,10,20,15,0.9,-1,-1,-1\n2,-1,11,10,20,15,0.9,-1,-1,-1\n"
                                    "3,-1,12,10,20,15,0.9,-1,-1,-1\n");
    add("DET", d / "det.txt");
    test::write_text(d / "det_outside.txt", "1,-1,10,10,20,15,0.9,-1,-1,-1\n40,-1,11,10,20,15,0.9,-1,-1,-1\n");
    add("DET_OUTSIDE", d / "det_outside.txt");
    // A tracker's results of one sequence, and a folder whose second line is cut short.
    test::write_text(d / "tracks" / "0000.txt", "0 1 Car -1 -1 -1 1 1 9 9 -1 -1 -1 -1 -1 -1 -1 -1 1\n");
    add("TRACKS", d / "tracks");
    test::write_text(d / "badtracks" / "0000.txt", "0 1 Car -1 -1 -1 1 1 9 9 -1 -1 -1 -1 -1 -1 -1 -1 1\n1 1 Car\n");
    add("BADTRACKS", d / "badtracks");
    write_track_store(d / "store", test::generated_tracks(3, 2, 30, 7, Split::Train, "v"));
    add("STORE", d / "store");
    add("CONV1D", test::source_dir() / "models" / "kitti" / "conv1d.pt");
    add("XOE", test::source_dir() / "models" / "kitti" / "rnn-ed-xoe.pt");
    add("CALIB", test::source_dir() / "tests" / "data" / "kitti-calib-p2.txt");
    test::write_text(d / "newer.pt", "fvl-checkpoint\n{\"format\": \"fvl-checkpoint\", \"version\": 99}\n");
    add("NEWER", d / "newer.pt");
  }
  /// The command with every {NAME} replaced; {OUT} by a fresh folder of row `row`.
  std::string expand(std::string s, int row) const {
    auto values = values_;
    values["OUT"] = (dir_.path() / ("out-" + std::to_string(row))).string();
    for (const auto& [k, v] : values) s = std::regex_replace(s, std::regex("\\{" + k + "\\}"), v);
    return s;
  }

 private:
  static std::string fmt(int i) {
    char b[16];
    std::snprintf(b, sizeof b, "%06d.png", i);
    return b;
  }
  void add(const std::string& name, const fs::path& p) { values_[name] = p.string(); }
  TempDir dir_;
  std::map<std::string, std::string> values_;
};

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

TEST(CliBadInputs, EveryCaseFailsWithStatus2NamingTheCulprit) {
  const Fixtures f;
  int row = 0, failures = 0;
  for (const BadInput& c : kCases) {
    ++row;
    const std::string command = f.expand(c.command, row);
    const std::string word = f.expand(c.word, row);
    const auto r = test::run_cli(command);
    const bool ok = r.exit_code == c.status && lower(r.output).find(lower(word)) != std::string::npos;
    if (!ok) ++failures;
    EXPECT_TRUE(ok) << "row " << row << ": fvl " << command << "\n  expected status " << c.status
                    << " and an error naming '" << word << "'; got status " << r.exit_code << ":\n"
                    << r.output;
    // The one message of a bad input, not a crash's trace.
    EXPECT_EQ(r.output.find("terminate called"), std::string::npos) << command;
    // The library names settings (core/setting.hpp); fvl says them as its flags.
    EXPECT_EQ(r.output.find(kSettingQuote), std::string::npos) << "a setting not put in fvl's words: " << r.output;
  }
  std::printf("%zu bad-input cases, %d failed\n", std::size(kCases), failures);
}

}  // namespace
}  // namespace fvl

namespace fvl {
namespace {

// run_cli runs fvl's commands in forks of this program (support/forked_cli.cpp): each answers as
// the binary does, status and output alike, in the caller's folder and environment.
TEST(CliBadInputs, ForkedCommandsAnswerAsTheBinaryDoes) {
  if (const char* mode = std::getenv("FVL_TEST_CLI"); mode && std::string(mode) == "exec")
    GTEST_SKIP() << "FVL_TEST_CLI=exec: every command starts the binary";
  const TempDir d;
  test::write_text(d / "calib.txt", "P2: 1 2 3\n");
  const std::string models = (d / "no-models").string();
  const test::ScopedEnv env({{"FVL_MODELS_DIR", models.c_str()}});
  const std::vector<std::string> commands{
      "--version", "nosuch", "train --help", "simulate --videos 0 --out " + (d / "o").string(),
      "simulate --videos 1 --camera " + (d / "calib.txt").string() + " --out " + (d / "o").string(),
      "predict --frames " + d.path().string() + " --out " + (d / "p").string()};
  for (const std::string& args : commands) {
    const auto forked = test::run_cli_forked(args);
    ASSERT_TRUE(forked) << "not run in a fork: " << args;
    const auto binary = test::run_shell(test::quoted(test::cli_path()) + " --quiet " + args);
    EXPECT_EQ(forked->exit_code, binary.exit_code) << args;
    EXPECT_EQ(forked->output, binary.output) << args;
  }
}

}  // namespace
}  // namespace fvl

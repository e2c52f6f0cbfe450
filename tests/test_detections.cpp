// Detection files: the real PointRCNN output of the data folder (docs/DATA.md), MOT Challenge variants, the MOT writer's
// round trip, and every bad-input path naming the file and line.
#include <gtest/gtest.h>

#include <fstream>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/data/detections.hpp"
#include "support/test_support.hpp"

namespace fvl {
namespace {

namespace fs = std::filesystem;

fs::path pointrcnn_dir() { return test::kitti_dir() / "pointrcnn_car"; }

std::size_t count_lines(const fs::path& p) {
  const std::string s = read_file(p);
  return static_cast<std::size_t>(std::count(s.begin(), s.end(), '\n'));
}

TEST(PointRcnn, ReadsTheRealFile) {
  const fs::path file = pointrcnn_dir() / "0000.txt";
  if (!fs::exists(file)) GTEST_SKIP() << test::missing_data(fs::relative(file, test::data_dir()));
  const auto dets = read_detections(file);
  // Every line but 0000.txt:614 (frame 115, x1 = x2 = 1241: clipped to nothing at the border).
  ASSERT_EQ(dets.size(), count_lines(file) - 1);
  // First line: 0,2,298.3125,165.1800,458.2292,293.4391,8.2981,...
  const Detection& d = dets.front();
  EXPECT_EQ(d.frame, 0);
  EXPECT_EQ(d.id, -1);
  EXPECT_EQ(d.class_id, 2);
  EXPECT_DOUBLE_EQ(d.score, 8.2981);
  EXPECT_EQ(d.visibility, -1);
  EXPECT_DOUBLE_EQ(d.box.x1(), 298.3125);
  EXPECT_DOUBLE_EQ(d.box.y1(), 165.18);
  EXPECT_NEAR(d.box.x2(), 458.2292, 1e-9);
  EXPECT_NEAR(d.box.y2(), 293.4391, 1e-9);
  EXPECT_NEAR(d.box.w, 458.2292 - 298.3125, 1e-9);
  // Negative scores (PointRCNN's are logits) are kept as they are: third line.
  EXPECT_DOUBLE_EQ(dets[2].score, -0.4501);
  EXPECT_EQ(dets.back().frame, 153);
  // The clipped box of frame 115 is not among them; the others of frame 115 are.
  for (const auto& x : dets) EXPECT_TRUE(x.box.w > 0 && x.box.h > 0);
  EXPECT_TRUE(std::any_of(dets.begin(), dets.end(), [](const Detection& x) { return x.frame == 115; }));
  // Auto and explicit agree.
  const auto explicit_kitti = read_detections(file, DetectionFormat::KittiDetector);
  ASSERT_EQ(explicit_kitti.size(), dets.size());
  EXPECT_EQ(explicit_kitti.back().box, dets.back().box);
}

TEST(PointRcnn, ReadsEverySequence) {
  if (!fs::exists(pointrcnn_dir())) GTEST_SKIP() << test::missing_data("kitti-tracking/pointrcnn_car");
  std::size_t total = 0, lines = 0, files = 0;
  for (const auto& e : fs::directory_iterator(pointrcnn_dir())) {
    if (e.path().extension() != ".txt") continue;
    const auto dets = read_detections(e.path());
    ++files;
    total += dets.size();
    lines += count_lines(e.path());
    for (std::size_t i = 1; i < dets.size(); ++i) ASSERT_LE(dets[i - 1].frame, dets[i].frame) << e.path();
    for (const auto& d : dets) ASSERT_EQ(d.class_id, 2) << e.path();
  }
  EXPECT_EQ(files, 21u);
  // 0000.txt:614 and four lines of 0019.txt have boxes clipped to zero width.
  EXPECT_EQ(lines, 48553u);
  EXPECT_EQ(total, lines - 5);
}

TEST(PointRcnn, NotMot) {
  const fs::path file = pointrcnn_dir() / "0001.txt";
  if (!fs::exists(file)) GTEST_SKIP() << test::missing_data(fs::relative(file, test::data_dir()));
  try {
    read_detections(file, DetectionFormat::Mot);
    FAIL() << "a KITTI file read as MOT";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), file.string() + ":1");
    EXPECT_NE(std::string(e.what()).find("got 15"), std::string::npos) << e.what();
  }
}

TEST(Mot, GroundTruthNineFields) {
  test::TempDir tmp("det");
  const fs::path f = tmp / "gt.txt";
  test::write_text(f, "1,1,912,484,97,109,0,7,1\n1,2,1338,418,167,379,1,1,0.86\n2,1,913.5,483,97,109,1,1,0\n");
  const auto d = read_detections(f);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_EQ(d[0].frame, 1);
  EXPECT_EQ(d[0].id, 1);
  EXPECT_DOUBLE_EQ(d[0].box.cx, 912 + 97 / 2.0);
  EXPECT_DOUBLE_EQ(d[0].box.cy, 484 + 109 / 2.0);
  EXPECT_DOUBLE_EQ(d[0].box.w, 97);
  EXPECT_DOUBLE_EQ(d[0].box.h, 109);
  EXPECT_DOUBLE_EQ(d[0].score, 0);  // MOT's "consider" flag
  EXPECT_EQ(d[0].class_id, 7);
  EXPECT_DOUBLE_EQ(d[0].visibility, 1);
  EXPECT_DOUBLE_EQ(d[1].visibility, 0.86);
  EXPECT_DOUBLE_EQ(d[2].box.x1(), 913.5);
}

TEST(Mot, DetectionVariants) {
  test::TempDir tmp("det");
  // MOT16 detections: score then -1,-1,-1.
  test::write_text(tmp / "det10.txt", "1,-1,1359.1,413.27,120.26,362.77,2.3092,-1,-1,-1\n");
  auto d = read_detections(tmp / "det10.txt");
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].id, -1);
  EXPECT_DOUBLE_EQ(d[0].score, 2.3092);
  EXPECT_EQ(d[0].class_id, -1);
  EXPECT_EQ(d[0].visibility, -1);
  EXPECT_DOUBLE_EQ(d[0].box.x1(), 1359.1);
  // Minimal 6 fields: defaults for the rest.
  test::write_text(tmp / "min.txt", "3,7,10,20,30,40\n");
  d = read_detections(tmp / "min.txt");
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].frame, 3);
  EXPECT_EQ(d[0].id, 7);
  EXPECT_EQ(d[0].box, (Box{25, 40, 30, 40}));
  EXPECT_EQ(d[0].score, 1.0);
  EXPECT_EQ(d[0].class_id, -1);
  EXPECT_EQ(d[0].visibility, -1);
  // 7 fields: with a score.
  test::write_text(tmp / "seven.txt", "3,-1,10,20,30,40,0.75\n");
  EXPECT_DOUBLE_EQ(read_detections(tmp / "seven.txt")[0].score, 0.75);
}

TEST(Mot, TolerantSyntax) {
  test::TempDir tmp("det");
  // BOM, comments, blank lines, CRLF, blanks around commas, integral floats (numpy.savetxt),
  // '+' signs, a trailing comma, and a blank-separated line.
  test::write_text(tmp / "t.txt",
                   "\xEF\xBB\xBF# frame,id,x,y,w,h\r\n"
                   "\r\n"
                   "1.00, -1.00 , 10.5, 20, +30, 40,\r\n"
                   "   \n"
                   "2 4 1 2 3 4\n");
  const auto d = read_detections(tmp / "t.txt");
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].frame, 1);
  EXPECT_EQ(d[0].id, -1);
  EXPECT_EQ(d[0].box, (Box{25.5, 40, 30, 40}));
  EXPECT_EQ(d[1].frame, 2);
  EXPECT_EQ(d[1].id, 4);
  EXPECT_EQ(d[1].box, (Box{2.5, 4, 3, 4}));
}

TEST(Mot, EmptyFileHasNoDetections) {
  test::TempDir tmp("det");
  test::write_text(tmp / "empty.txt", "");
  EXPECT_TRUE(read_detections(tmp / "empty.txt").empty());
  test::write_text(tmp / "comments.txt", "# nothing detected\n\n");
  EXPECT_TRUE(read_detections(tmp / "comments.txt").empty());
}

TEST(Mot, WriteSortsAndRoundTrips) {
  test::TempDir tmp("det");
  std::vector<Detection> in;
  in.push_back({5, 2, Box::from_corners(10, 20, 40, 60), 0.5, 1, 0.25});
  in.push_back({1, 9, Box{100.1, 200.2, 30.3, 40.4}, 0.987654321, -1, -1});
  in.push_back({5, -1, Box{7, 8, 2, 4}, 1, 3, 1});
  in.push_back({1, 3, Box{1.0 / 3.0, 2.0 / 3.0, 1e-3, 1e6}, -2.5, 0, 0});
  const fs::path f = tmp / "sub" / "out.txt";
  write_mot(f, in);
  const std::string text = read_file(f);
  // Sorted by frame, then id; x, y the top-left corner; shortest exact numbers.
  EXPECT_EQ(text.substr(0, text.find('\n')), "1,3,0.3328333333333333,-499999.3333333333,0.001,1000000,-2.5,0,0");
  EXPECT_NE(text.find("\n5,-1,6,6,2,4,1,3,1\n5,2,10,20,30,40,0.5,1,0.25\n"), std::string::npos) << text;

  const auto out = read_detections(f);
  ASSERT_EQ(out.size(), 4u);
  const int order[] = {3, 1, 2, 0};
  for (int k = 0; k < 4; ++k) {
    const Detection& a = in[order[k]];
    const Detection& b = out[k];
    SCOPED_TRACE(k);
    EXPECT_EQ(b.frame, a.frame);
    EXPECT_EQ(b.id, a.id);
    EXPECT_NEAR(b.box.cx, a.box.cx, 1e-9 * std::max(1.0, std::abs(a.box.cx)));
    EXPECT_NEAR(b.box.cy, a.box.cy, 1e-9 * std::max(1.0, std::abs(a.box.cy)));
    EXPECT_DOUBLE_EQ(b.box.w, a.box.w);
    EXPECT_DOUBLE_EQ(b.box.h, a.box.h);
    EXPECT_DOUBLE_EQ(b.score, a.score);
    EXPECT_EQ(b.class_id, a.class_id);
    EXPECT_DOUBLE_EQ(b.visibility, a.visibility);
  }
  // Writing what was read gives the same file.
  write_mot(tmp / "again.txt", out);
  EXPECT_EQ(read_file(tmp / "again.txt"), text);
  // An empty list writes an empty file.
  write_mot(tmp / "none.txt", {});
  EXPECT_EQ(read_file(tmp / "none.txt"), "");
}

TEST(Mot, WriteRefusesBadDetectionsAndKeepsTheOldFile) {
  test::TempDir tmp("det");
  const fs::path f = tmp / "out.txt";
  test::write_text(f, "old\n");
  const Detection good{1, 1, Box{10, 10, 4, 4}, 1, -1, -1};
  std::vector<std::vector<Detection>> bad = {
      {good, {1, 1, Box{std::nan(""), 10, 4, 4}, 1, -1, -1}},
      {good, {1, 1, Box{10, 10, 0, 4}, 1, -1, -1}},
      {good, {1, 1, Box{10, 10, 4, 4}, std::nan(""), -1, -1}},
      {good, {-1, 1, Box{10, 10, 4, 4}, 1, -1, -1}},
      {good, {1, 1, Box{10, 10, 4, 4}, 1, -1, 1.5}},
  };
  for (const auto& dets : bad) {
    try {
      write_mot(f, dets);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.where(), f.string());
      EXPECT_NE(std::string(e.what()).find("detection 1"), std::string::npos) << e.what();
    }
    EXPECT_EQ(read_file(f), "old\n");
  }
}

struct BadCase {
  const char* name;
  const char* text;
  int line;
  const char* message;
};

TEST(Detections, EveryBadInputNamesFileAndLine) {
  const BadCase cases[] = {
      {"not a number", "1,1,10,20,30,40\n2,1,abc,20,30,40\n", 2, "field 3 (x): expected a number, got \"abc\""},
      {"nan", "1,1,nan,20,30,40\n", 1, "field 3 (x) is NaN"},
      {"inf", "1,1,10,inf,30,40\n", 1, "field 4 (y) is not finite"},
      {"overflow", "1,1,10,1e999,30,40\n", 1, "field 4 (y) is not finite"},
      {"empty field", "1,1,,20,30,40\n", 1, "field 3 (x): expected a number, got \"\""},
      {"junk after number", "1,1,10px,20,30,40\n", 1, "expected a number"},
      {"zero width", "1,1,10,20,0,40\n", 1, "box of non-positive size: w = 0, h = 40"},
      {"negative height", "# c\n1,1,10,20,30,-4\n", 2, "box of non-positive size"},
      {"negative frame", "-1,1,10,20,30,40\n", 1, "frame must be non-negative"},
      {"fractional frame", "1.5,1,10,20,30,40\n", 1, "field 1 (frame): expected an integer, got \"1.5\""},
      {"bad id", "1,-2,10,20,30,40\n", 1, "id must be -1"},
      {"fractional class", "1,1,10,20,30,40,1,1.5,1\n", 1, "field 8 (class): expected an integer"},
      {"visibility", "1,1,10,20,30,40,1,1,2\n", 1, "visibility must be in [0, 1] or -1"},
      {"field count changes", "1,1,10,20,30,40,1,1,1\n2,1,10,20,30,40,1\n", 2,
       "expected 9 fields like the first data line, got 7"},
      {"too few", "1,1,10,20,30\n", 1, "expected 6 to 10 (MOT Challenge) or 15 (KITTI detector) fields, got 5"},
      {"too many", "1,1,10,20,30,40,1,1,1,1,1\n", 1, "got 11"},
      {"kitti nan", "0,2,298.3,165.1,458.2,293.4,8.3,1.9,1.8,nan,-4.5,1.8,13.5,-2.1,-1.8\n", 1,
       "field 10 (l) is NaN"},
      {"kitti reversed", "0,2,458.2,165.1,298.3,293.4,8.3,1.9,1.8,4.7,-4.5,1.8,13.5,-2.1,-1.8\n", 1,
       "box with x2 < x1"},
      {"kitti type", "0,car,298.3,165.1,458.2,293.4,8.3,1.9,1.8,4.7,-4.5,1.8,13.5,-2.1,-1.8\n", 1,
       "field 2 (type): expected a number"},
      {"kitti short line", "0,2,298.3,165.1,458.2,293.4,8.3,1.9,1.8,4.7,-4.5,1.8,13.5,-2.1,-1.8\n"
                           "1,2,298.3,165.1,458.2,293.4,8.3\n", 2, "expected 15 fields like the first data line, got 7"},
  };
  test::TempDir tmp("det");
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const fs::path f = tmp / "bad.txt";
    test::write_text(f, c.text);
    try {
      const auto d = read_detections(f);
      ADD_FAILURE() << "accepted, " << d.size() << " detections";
    } catch (const InputError& e) {
      EXPECT_EQ(e.where(), f.string() + ":" + std::to_string(c.line));
      EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).rfind(f.string() + ":" + std::to_string(c.line) + ": ", 0), 0u) << e.what();
    }
  }
}

TEST(Detections, ExplicitFormatMismatchAndMissingFile) {
  test::TempDir tmp("det");
  test::write_text(tmp / "mot.txt", "1,1,10,20,30,40,1,1,1\n");
  EXPECT_THROW(read_detections(tmp / "mot.txt", DetectionFormat::KittiDetector), InputError);
  EXPECT_EQ(read_detections(tmp / "mot.txt", DetectionFormat::Mot).size(), 1u);
  try {
    read_detections(tmp / "missing.txt");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), (tmp / "missing.txt").string());
  }
}

TEST(Detections, KittiZeroSizeBoxIsSkipped) {
  test::TempDir tmp("det");
  test::write_text(tmp / "k.txt",
                   "115,2,1241.0000,185.4478,1241.0000,374.0000,0.1167,1.5857,1.6584,4.0538,5.0250,1.6991,4.4279,-0.8201,-1.6686\n"
                   "115,2,600,150,700,200,2.5,1.5,1.6,4.0,1.0,1.7,20.0,0.1,0.05\n"
                   "116,2,600,150,700,150,2.5,1.5,1.6,4.0,1.0,1.7,20.0,0.1,0.05\n");
  const auto d = read_detections(tmp / "k.txt");
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].box, Box::from_corners(600, 150, 700, 200));
  EXPECT_DOUBLE_EQ(d[0].score, 2.5);
  EXPECT_EQ(d[0].frame, 115);
}

}  // namespace
}  // namespace fvl

// `fvl eval` end to end: the Table II layout on KITTI, JSON output, and errors on bad input.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "support/test_support.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::run_cli;
using test::TempDir;

TEST(CliEval, KittiValidationBaselines) {
  if (!fs::exists(test::kitti_dir() / "label_02")) GTEST_SKIP() << test::missing_data("kitti-tracking/label_02");
  TempDir tmp;
  const auto json_path = tmp / "eval.json";
  const auto r = run_cli("eval --data '" + test::kitti_dir().string() + "' --models linear,constaccel --json '" + json_path.string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("Linear"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ConstAccel"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Challenging Cases"), std::string::npos) << r.output;
  std::ifstream in(json_path);
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["rows"].size(), 2u);
  EXPECT_GT(j["windows"].get<int>(), 5000);
  EXPECT_EQ(j["easy_windows"].get<int>() + j["challenging_windows"].get<int>(), j["windows"].get<int>());
  const double lin = j["rows"][0]["all"]["fde"], ca = j["rows"][1]["all"]["fde"];
  EXPECT_GT(lin, 0);
  EXPECT_GT(ca, 0);
  // The easy cases are easier than the challenging ones for both baselines.
  for (int k = 0; k < 2; ++k)
    EXPECT_LT(j["rows"][k]["easy"]["fde"].get<double>(), j["rows"][k]["challenging"]["fde"].get<double>());
}

TEST(CliEval, BadInputExitsNonZeroAndKeepsEarlierOutput) {
  TempDir tmp;
  const auto json_path = tmp / "eval.json";
  test::write_text(json_path, "{\"earlier\": true}\n");
  test::write_text(tmp / "kitti" / "label_02" / "0000.txt", "0 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10\n");
  const auto r = run_cli("eval --data '" + (tmp / "kitti").string() + "' --json '" + json_path.string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("0000.txt:1"), std::string::npos) << r.output;
  std::ifstream in(json_path);
  EXPECT_EQ(nlohmann::json::parse(in)["earlier"], true);

  const auto missing = run_cli("eval --data '" + (tmp / "nothing").string() + "'");
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.output.find("does not exist"), std::string::npos) << missing.output;

  const auto unknown = run_cli("eval --data '" + (tmp / "kitti").string() + "' --models bogus");
  EXPECT_NE(unknown.exit_code, 0);
}

}  // namespace
}  // namespace fvl

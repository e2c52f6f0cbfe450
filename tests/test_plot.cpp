// Figures and tables as PNG and SVG: files decode, data lands where the axes say, ticks are the
// hand-worked 1-2-5 ones, labels are escaped, degenerate inputs still give a valid picture.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <regex>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/plot/plot.hpp"
#include "support/test_support.hpp"

namespace fvl::plot {
namespace {

namespace fs = std::filesystem;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::vector<double> v(std::initializer_list<double> l) { return l; }

/// Colour distance of pixel (x, y) of a BGR image from an RGB colour (max channel difference).
int distance(const cv::Mat& img, double x, double y, const Color& c) {
  const cv::Vec3b p = img.at<cv::Vec3b>(static_cast<int>(std::lround(y)), static_cast<int>(std::lround(x)));
  return std::max({std::abs(p[2] - c[0]), std::abs(p[1] - c[1]), std::abs(p[0] - c[2])});
}
/// True when some pixel within `r` of (x, y) has colour `c` (give or take anti-aliasing).
bool has_color_near(const cv::Mat& img, double x, double y, const Color& c, int r = 1, int tol = 40) {
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx)
      if (distance(img, x + dx, y + dy, c) <= tol) return true;
  return false;
}

/// A small XML well-formedness check: tags balance, attributes are quoted, '&' starts a known
/// entity, no '<' inside text or attribute values.
::testing::AssertionResult well_formed_xml(const std::string& s) {
  std::vector<std::string> stack;
  std::size_t i = 0;
  if (s.rfind("<?xml", 0) != 0) return ::testing::AssertionFailure() << "no XML declaration";
  i = s.find("?>") + 2;
  const std::regex entity("^&(amp|lt|gt|quot|apos|#[0-9]+|#x[0-9a-fA-F]+);");
  while (i < s.size()) {
    if (s[i] == '&') {
      std::smatch m;
      const std::string rest = s.substr(i, 12);
      if (!std::regex_search(rest, m, entity)) return ::testing::AssertionFailure() << "bad entity at " << i;
      i += m.length(0);
      continue;
    }
    if (s[i] != '<') {
      if (s[i] == '>') return ::testing::AssertionFailure() << "stray '>' at " << i;
      ++i;
      continue;
    }
    std::size_t j = i + 1;
    const bool closing = s[j] == '/';
    if (closing) ++j;
    std::size_t name_end = j;
    while (name_end < s.size() && (std::isalnum(static_cast<unsigned char>(s[name_end])) || s[name_end] == ':'))
      ++name_end;
    const std::string name = s.substr(j, name_end - j);
    if (name.empty()) return ::testing::AssertionFailure() << "bad tag at " << i;
    // Attributes: name="value" pairs until '>' or '/>'.
    std::size_t k = name_end;
    bool self_closing = false;
    for (;;) {
      while (k < s.size() && std::isspace(static_cast<unsigned char>(s[k]))) ++k;
      if (k >= s.size()) return ::testing::AssertionFailure() << "unterminated tag " << name;
      if (s[k] == '>') break;
      if (s.compare(k, 2, "/>") == 0) {
        self_closing = true;
        ++k;
        break;
      }
      const std::size_t eq = s.find('=', k);
      if (eq == std::string::npos || s[eq + 1] != '"')
        return ::testing::AssertionFailure() << "unquoted attribute in " << name << " at " << k;
      const std::size_t close = s.find('"', eq + 2);
      const std::string value = s.substr(eq + 2, close - eq - 2);
      if (value.find('<') != std::string::npos) return ::testing::AssertionFailure() << "'<' in attribute";
      k = close + 1;
    }
    if (closing) {
      if (stack.empty() || stack.back() != name)
        return ::testing::AssertionFailure() << "</" << name << "> does not close <" << (stack.empty() ? "" : stack.back()) << ">";
      stack.pop_back();
    } else if (!self_closing) {
      stack.push_back(name);
    }
    i = k + 1;
  }
  if (!stack.empty()) return ::testing::AssertionFailure() << "<" << stack.back() << "> not closed";
  return ::testing::AssertionSuccess();
}

std::string fmt2(double a, double b) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2f,%.2f", a, b);
  return buf;
}

/// Pictures for a person to look at: FVL_PLOT_DEMO_DIR=/some/folder keeps them.
fs::path demo_path(const test::TempDir& tmp, const std::string& name) {
  if (const char* d = std::getenv("FVL_PLOT_DEMO_DIR")) return fs::path(d) / name;
  return tmp / name;
}

// --- palette and ticks ---------------------------------------------------------------------------

TEST(Palette, OkabeItoDistinctAndWrapping) {
  EXPECT_EQ(palette(0), (Color{0, 114, 178}));
  EXPECT_EQ(palette(1), (Color{213, 94, 0}));
  for (std::size_t i = 0; i < 8; ++i)
    for (std::size_t j = i + 1; j < 8; ++j) EXPECT_NE(palette(i), palette(j)) << i << " " << j;
  EXPECT_EQ(palette(8), palette(0));
  EXPECT_EQ(palette(19), palette(3));
}

TEST(Palette, DashesTellApartTheSeriesThatShareAColour) {
  for (std::size_t i = 0; i < 8; ++i) EXPECT_EQ(dash_for(i), Dash::Solid) << i;
  for (std::size_t i = 8; i < 16; ++i) EXPECT_EQ(dash_for(i), Dash::Dashed) << i;
  for (std::size_t i = 16; i < 24; ++i) EXPECT_EQ(dash_for(i), Dash::Dotted) << i;
  EXPECT_EQ(dash_for(24), Dash::Solid);
  // No two of the first 24 series look alike.
  for (std::size_t i = 0; i < 24; ++i)
    for (std::size_t j = i + 1; j < 24; ++j)
      EXPECT_FALSE(palette(i) == palette(j) && dash_for(i) == dash_for(j)) << i << " " << j;
}

TEST(NiceTicks, HandWorkedSteps) {
  // [0, 10], at most 6: step 1 gives 11 ticks, 2 gives 6.
  Ticks t = nice_ticks(0, 10, 6);
  EXPECT_DOUBLE_EQ(t.step, 2);
  EXPECT_EQ(t.values, v({0, 2, 4, 6, 8, 10}));
  EXPECT_EQ(t.labels, (std::vector<std::string>{"0", "2", "4", "6", "8", "10"}));
  // At most 5: step 2 gives 6, so 5: 0, 5, 10.
  t = nice_ticks(0, 10, 5);
  EXPECT_DOUBLE_EQ(t.step, 5);
  EXPECT_EQ(t.values, v({0, 5, 10}));
  // Not starting on a tick: [-3.2, 7.9] at most 8: step 1 gives 11, step 2 gives -2..6 (5 ticks).
  t = nice_ticks(-3.2, 7.9, 8);
  EXPECT_DOUBLE_EQ(t.step, 2);
  EXPECT_EQ(t.values, v({-2, 0, 2, 4, 6}));
  EXPECT_EQ(t.labels, (std::vector<std::string>{"-2", "0", "2", "4", "6"}));
  // Decimals follow the step: [0.013, 0.087] at most 5: 0.01 gives 8, 0.02 gives 4.
  t = nice_ticks(0.013, 0.087, 5);
  EXPECT_NEAR(t.step, 0.02, 1e-15);
  ASSERT_EQ(t.labels, (std::vector<std::string>{"0.02", "0.04", "0.06", "0.08"}));
  EXPECT_NEAR(t.values[2], 0.06, 1e-15);
  // A step of 0.5: one decimal, zero printed as "0" (never "-0.0").
  t = nice_ticks(-1.1, 1.2, 6);
  EXPECT_DOUBLE_EQ(t.step, 0.5);
  EXPECT_EQ(t.labels, (std::vector<std::string>{"-1.0", "-0.5", "0", "0.5", "1.0"}));
  // Reversed bounds are the same range.
  EXPECT_EQ(nice_ticks(10, 0, 6).values, nice_ticks(0, 10, 6).values);
}

TEST(NiceTicks, LargeSmallAndDegenerate) {
  Ticks t = nice_ticks(0, 4e6, 5);  // step 1e6
  EXPECT_DOUBLE_EQ(t.step, 1e6);
  EXPECT_EQ(t.labels, (std::vector<std::string>{"0", "1e6", "2e6", "3e6", "4e6"}));
  t = nice_ticks(2.5e-5, 3.6e-5, 3);  // step 5e-6
  EXPECT_EQ(t.labels, (std::vector<std::string>{"2.5e-5", "3e-5", "3.5e-5"}));
  t = nice_ticks(1000, 5000, 5);
  EXPECT_EQ(t.labels, (std::vector<std::string>{"1000", "2000", "3000", "4000", "5000"}));
  t = nice_ticks(3, 3, 5);
  EXPECT_EQ(t.values, v({3}));
  EXPECT_TRUE(nice_ticks(kNaN, 1, 5).values.empty());
  EXPECT_TRUE(nice_ticks(0, std::numeric_limits<double>::infinity(), 5).values.empty());
  // Near the limits of double: no overflow, at most the asked count.
  t = nice_ticks(-1e308, 1e308, 5);
  EXPECT_GE(t.values.size(), 2u);
  EXPECT_LE(t.values.size(), 5u);
  for (double x : t.values) EXPECT_TRUE(std::isfinite(x));
  EXPECT_EQ(t.labels.front(), "-1e308");
  EXPECT_EQ(t.labels.back(), "1e308");
  // max_ticks below 2 counts as 2.
  EXPECT_LE(nice_ticks(0, 10, 0).values.size(), 2u);
}

// --- figures --------------------------------------------------------------------------------------

TEST(Figure, PngHasTheSizeAndTheLineWhereTheAxesSay) {
  test::TempDir tmp("plot");
  Figure fig("Error against horizon", "horizon (frames)", "FDE (pixels)");
  fig.line("RNN-ED-XOE", v({0, 10}), v({0, 10}));
  const fs::path png = tmp / "line.png";
  fig.save(png);
  const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 900);
  EXPECT_EQ(img.rows, 560);
  const PlotArea a = fig.plot_area();
  EXPECT_GT(a.width, 500);
  EXPECT_GT(a.height, 350);
  EXPECT_LT(a.x_min, 0);
  EXPECT_GT(a.x_max, 10);
  // Along the whole line the pixels have the line's colour: the legend hides none of it.
  for (double t = 0; t <= 10; t += 0.5)
    EXPECT_TRUE(has_color_near(img, a.px(t), a.py(t), palette(0))) << "at " << t;
  // Off the line: background.
  EXPECT_TRUE(has_color_near(img, a.px(7.5), a.py(2.5), {255, 255, 255}, 0, 0));
  EXPECT_TRUE(has_color_near(img, 2, 2, {255, 255, 255}, 0, 0));
  // Someone wrote the labels: dark pixels left of the axes and under them.
  int dark_left = 0, dark_below = 0;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < static_cast<int>(a.left) - 4; ++x) dark_left += distance(img, x, y, {34, 34, 34}) < 100;
  for (int y = static_cast<int>(a.top + a.height) + 3; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) dark_below += distance(img, x, y, {34, 34, 34}) < 100;
  EXPECT_GT(dark_left, 200);
  EXPECT_GT(dark_below, 200);
}

/// Along the row of data y = `y`, from data x 1 to 9: how many pixels have colour `c`, and how
/// many runs of them there are (one for a solid line, many for a dashed one).
std::pair<int, int> stroke_along(const cv::Mat& img, const PlotArea& a, double y, const Color& c) {
  int on = 0, runs = 0;
  bool prev = false;
  for (int x = static_cast<int>(a.px(1)); x <= static_cast<int>(a.px(9)); ++x) {
    const bool hit = distance(img, x, a.py(y), c) <= 60;
    on += hit;
    runs += hit && !prev;
    prev = hit;
  }
  return {on, runs};
}

TEST(Figure, SeriesPastThePaletteAreDashedThenDotted) {
  test::TempDir tmp("plot");
  Figure fig("", "x", "y");
  for (int i = 0; i < 17; ++i) fig.line("", v({0, 10}), v({double(2 * i), double(2 * i)}));
  const fs::path png = demo_path(tmp, "dashes.png");
  fig.save(png);
  const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  const PlotArea a = fig.plot_area();
  const int length = static_cast<int>(a.px(9)) - static_cast<int>(a.px(1)) + 1;
  const auto [solid_on, solid_runs] = stroke_along(img, a, 0, palette(0));
  const auto [dashed_on, dashed_runs] = stroke_along(img, a, 16, palette(8));
  const auto [dotted_on, dotted_runs] = stroke_along(img, a, 32, palette(16));
  EXPECT_EQ(solid_on, length);
  EXPECT_EQ(solid_runs, 1);
  // A dash every 12 px, a dot every 4.5 px; each is partly gap (the round ends of the 2.2 px
  // stroke and the anti-aliasing take some of the gap).
  EXPECT_GT(dashed_runs, length / 14);
  EXPECT_GT(dashed_on, length * 4 / 10);
  EXPECT_LT(dashed_on, length * 85 / 100);
  EXPECT_GT(dotted_runs, 2 * dashed_runs);
  EXPECT_GT(dotted_on, length / 5);
  EXPECT_LT(dotted_on, length * 85 / 100);

  // The SVG carries the same pieces: the dashed series is many short polylines.
  const fs::path svg = tmp / "dashes.svg";
  fig.save(svg);
  const std::string s = read_file(svg);
  EXPECT_TRUE(well_formed_xml(s));
  std::size_t polylines = 0;
  for (std::size_t at = s.find("<polyline"); at != std::string::npos; at = s.find("<polyline", at + 1)) ++polylines;
  EXPECT_GT(polylines, static_cast<std::size_t>(dashed_runs + dotted_runs));
}

TEST(Figure, NanBreaksTheLine) {
  test::TempDir tmp("plot");
  Figure fig("gap", "x", "y");
  fig.line("", v({0, 1, 2, 3, 4, 5, 6}), v({1, 1, 1, kNaN, 1, 1, 1}));
  fig.line("", v({0, 6}), v({0, 0}));  // a second line keeps y = 1 away from the frame
  fig.save(tmp / "gap.png");
  const cv::Mat img = cv::imread((tmp / "gap.png").string());
  const PlotArea a = fig.plot_area();
  EXPECT_TRUE(has_color_near(img, a.px(1), a.py(1), palette(0)));
  EXPECT_TRUE(has_color_near(img, a.px(5), a.py(1), palette(0)));
  EXPECT_FALSE(has_color_near(img, a.px(3), a.py(1), palette(0), 2, 80));
  EXPECT_TRUE(has_color_near(img, a.px(3), a.py(0), palette(1)));
}

TEST(Figure, SvgHasThePolylineAndEscapedLabels) {
  test::TempDir tmp("plot");
  Figure fig("a<b & \"c\" 'd'", "x > 0", "y & z");
  fig.line("R&D <best>", v({1, 2, 3}), v({4, 5, 7}), std::nullopt, true);
  fig.line("second", v({1, 2, 3}), v({6, kNaN, 4}));
  const fs::path svg = tmp / "fig.svg";
  fig.save(svg);
  const std::string s = read_file(svg);
  EXPECT_TRUE(well_formed_xml(s));
  EXPECT_NE(s.find("width=\"900\" height=\"560\""), std::string::npos);
  EXPECT_NE(s.find("a&lt;b &amp; &quot;c&quot; &apos;d&apos;"), std::string::npos);
  EXPECT_NE(s.find("x &gt; 0"), std::string::npos);
  EXPECT_NE(s.find("R&amp;D &lt;best&gt;"), std::string::npos);
  EXPECT_EQ(s.find("R&D"), std::string::npos);
  const PlotArea a = fig.plot_area();
  const std::string points = fmt2(a.px(1), a.py(4)) + " " + fmt2(a.px(2), a.py(5)) + " " + fmt2(a.px(3), a.py(7));
  EXPECT_NE(s.find("<polyline points=\"" + points + "\""), std::string::npos) << points;
  // The second line is broken by its NaN into two lone points, drawn as markers, no polyline.
  EXPECT_EQ(s.find(fmt2(a.px(1), a.py(6)) + " "), std::string::npos);
  char marker[96];
  std::snprintf(marker, sizeof marker, "<circle cx=\"%.2f\" cy=\"%.2f\"", a.px(3), a.py(4));
  EXPECT_NE(s.find(marker), std::string::npos) << marker;
  EXPECT_NE(s.find("stroke=\"#0072b2\""), std::string::npos);
  EXPECT_NE(s.find("stroke=\"#d55e00\""), std::string::npos);
}

TEST(Figure, ControlCharactersAndBadUtf8StayValidXml) {
  test::TempDir tmp("plot");
  Figure fig(std::string("bell\x07 and \xff\xfe bytes"), "\xce\xbc (mean)", "");
  fig.line("tab\there", v({0, 1}), v({0, 1}));
  fig.save(tmp / "ctl.svg");
  fig.save(tmp / "ctl.png");
  const std::string s = read_file(tmp / "ctl.svg");
  EXPECT_TRUE(well_formed_xml(s));
  EXPECT_EQ(s.find('\x07'), std::string::npos);
  EXPECT_EQ(s.find('\xff'), std::string::npos);
  EXPECT_NE(s.find("\xce\xbc (mean)"), std::string::npos);  // valid UTF-8 kept
}

TEST(Figure, UnknownExtensionIsAnErrorAndWritesNothing) {
  test::TempDir tmp("plot");
  Figure fig("t", "x", "y");
  fig.line("a", v({0, 1}), v({0, 1}));
  for (const char* name : {"fig.jpg", "fig", "fig.png.txt"}) {
    try {
      fig.save(tmp / name);
      ADD_FAILURE() << name << " was accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.where(), (tmp / name).string());
      EXPECT_NE(std::string(e.what()).find(".png or .svg"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(tmp / name));
  }
  EXPECT_THROW(save_table(tmp / "t.pdf", "t", {"a"}, {{"1"}}), InputError);
  EXPECT_TRUE(fs::is_empty(tmp.path()));
  // Upper-case extensions are fine.
  fig.save(tmp / "FIG.PNG");
  EXPECT_FALSE(cv::imread((tmp / "FIG.PNG").string()).empty());
}

TEST(Figure, ProgrammerErrorsAreInvalidArgument) {
  Figure fig("t", "x", "y");
  EXPECT_THROW(fig.line("a", v({0, 1}), v({0})), std::invalid_argument);
  EXPECT_THROW(fig.histogram("h", v({1, 2}), 0), std::invalid_argument);
  EXPECT_THROW(fig.histogram("h", v({1, 2}), 5, std::pair{3.0, 3.0}), std::invalid_argument);
  EXPECT_THROW(fig.size(10, 10), std::invalid_argument);
}

TEST(Figure, SavingReplacesTheFileAtomically) {
  test::TempDir tmp("plot");
  const fs::path png = tmp / "out" / "fig.png";  // the folder does not exist yet
  Figure small("t", "x", "y");
  small.line("a", v({0, 1}), v({0, 1})).size(400, 300);
  small.save(png);
  EXPECT_EQ(cv::imread(png.string()).cols, 400);
  Figure big("t", "x", "y");
  big.line("a", v({0, 1}), v({0, 1})).size(640, 480);
  big.save(png);
  const cv::Mat img = cv::imread(png.string());
  EXPECT_EQ(img.cols, 640);
  EXPECT_EQ(img.rows, 480);
  int files = 0;
  for (const auto& e : fs::directory_iterator(tmp / "out")) files += e.is_regular_file();
  EXPECT_EQ(files, 1);  // no temporaries left beside it
}

/// Every degenerate input draws a picture whose axes are valid ranges.
TEST(Figure, DegenerateInputsGiveValidPictures) {
  test::TempDir tmp("plot");
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<std::pair<std::string, Figure>> figs;
  figs.emplace_back("no_series", Figure("nothing", "x", "y"));
  figs.emplace_back("empty_series", Figure("empty", "x", "y"));
  figs.back().second.line("empty", {}, {});
  figs.emplace_back("single_point", Figure("one", "x", "y"));
  figs.back().second.line("one", v({3}), v({7}));
  figs.emplace_back("constant", Figure("constant", "x", "y"));
  figs.back().second.line("c", v({0, 1, 2}), v({5, 5, 5}));
  figs.emplace_back("constant_zero", Figure("zero", "x", "y"));
  figs.back().second.line("z", v({2, 2}), v({0, 0}));
  figs.emplace_back("all_nan", Figure("nan", "x", "y"));
  figs.back().second.line("n", v({kNaN, 1, kNaN}), v({1, kNaN, kNaN}));
  figs.emplace_back("infinite", Figure("inf", "x", "y"));
  figs.back().second.line("i", v({0, 1, 2}), v({inf, -inf, 3}));
  figs.emplace_back("huge", Figure("huge", "x", "y"));
  figs.back().second.line("h", v({-1e300, 1e300}), v({-1e300, 1e300}));
  figs.emplace_back("tiny_span", Figure("tiny", "x", "y"));
  figs.back().second.line("t", v({1e9, 1e9 + 1e-3}), v({1, 1 + 1e-12}));
  figs.emplace_back("log_nonpositive", Figure("log", "x", "y"));
  figs.back().second.line("l", v({0, 1, 2}), v({0, -1, 0})).log_y();
  figs.emplace_back("hist_empty", Figure("hist", "x", "count"));
  figs.back().second.histogram("h", {}, 10);
  figs.emplace_back("hist_constant", Figure("hist", "x", "count"));
  figs.back().second.histogram("h", v({2, 2, 2}), 5).log_y();
  figs.emplace_back("long_title", Figure(std::string(300, 'W'), std::string(200, 'x'), std::string(200, 'y')));
  figs.back().second.line("a very long legend label that would not fit in a corner at all, not even close", v({0, 1}),
                          v({0, 1}));
  figs.emplace_back("many_series", Figure("many", "x", "y"));
  for (int i = 0; i < 12; ++i) figs.back().second.line("series " + std::to_string(i), v({0, 1}), v({0.0 + i, 1.0 + i}));
  figs.emplace_back("tiny_figure", Figure("tiny", "x", "y"));
  figs.back().second.line("a", v({0, 1}), v({0, 1})).size(160, 120);
  for (auto& [name, fig] : figs) {
    SCOPED_TRACE(name);
    const PlotArea a = fig.plot_area();
    EXPECT_TRUE(std::isfinite(a.x_min) && std::isfinite(a.x_max) && a.x_max > a.x_min)
        << a.x_min << " " << a.x_max;
    EXPECT_TRUE(std::isfinite(a.y_min) && std::isfinite(a.y_max) && a.y_max > a.y_min)
        << a.y_min << " " << a.y_max;
    if (a.log_y) {
      EXPECT_GT(a.y_min, 0);
    }
    EXPECT_GT(a.width, 0);
    EXPECT_GT(a.height, 0);
    const fs::path png = demo_path(tmp, "degenerate_" + name + ".png");
    const fs::path svg = demo_path(tmp, "degenerate_" + name + ".svg");
    ASSERT_NO_THROW(fig.save(png));
    ASSERT_NO_THROW(fig.save(svg));
    EXPECT_FALSE(cv::imread(png.string()).empty());
    EXPECT_TRUE(well_formed_xml(read_file(svg)));
  }
}

TEST(Figure, LongLabelsAreCutToFit) {
  test::TempDir tmp("plot");
  Figure fig(std::string(300, 'W'), "short x", std::string(200, 'y'));
  fig.line(std::string(150, 'L'), v({0, 1}), v({0, 1}));
  fig.save(tmp / "long.svg");
  const std::string s = read_file(tmp / "long.svg");
  EXPECT_NE(s.find("W...</text>"), std::string::npos);
  EXPECT_EQ(s.find(std::string(300, 'W')), std::string::npos);
  EXPECT_NE(s.find("y...</text>"), std::string::npos);
  EXPECT_NE(s.find("L...</text>"), std::string::npos);
  EXPECT_NE(s.find(">short x</text>"), std::string::npos);  // what fits is kept whole
  // A label of multi-byte characters is cut between characters: the SVG stays valid UTF-8.
  Figure greek(std::string(), "", "");
  std::string mus;
  for (int i = 0; i < 200; ++i) mus += "\xce\xbc";
  greek.line(mus, v({0, 1}), v({0, 1}));
  greek.save(tmp / "greek.svg");
  const std::string g = read_file(tmp / "greek.svg");
  EXPECT_NE(g.find("\xce\xbc...</text>"), std::string::npos);
}

TEST(Figure, SinglePointAndConstantAreVisible) {
  test::TempDir tmp("plot");
  Figure one("one", "x", "y");
  one.line("p", v({3}), v({7}));
  one.save(tmp / "one.png");
  const PlotArea a = one.plot_area();
  EXPECT_LT(a.x_min, 3);
  EXPECT_GT(a.x_max, 3);
  EXPECT_LT(a.y_min, 7);
  EXPECT_GT(a.y_max, 7);
  EXPECT_TRUE(has_color_near(cv::imread((tmp / "one.png").string()), a.px(3), a.py(7), palette(0)));
}

TEST(Figure, HistogramCountsAndSharedBins) {
  test::TempDir tmp("plot");
  // [0, 1) gets 0, 0.5; [1, 2] gets 1, 1.5, 2 (the last bin includes the upper end); 3 is outside.
  Figure fig("hist", "value", "count");
  fig.histogram("a", v({0, 0.5, 1, 1.5, 2, 3, kNaN}), 2, std::pair{0.0, 2.0});
  fig.save(tmp / "hist.png");
  cv::Mat img = cv::imread((tmp / "hist.png").string());
  PlotArea a = fig.plot_area();
  EXPECT_DOUBLE_EQ(a.x_min, 0);
  EXPECT_DOUBLE_EQ(a.x_max, 2);
  EXPECT_DOUBLE_EQ(a.y_min, 0);
  EXPECT_TRUE(has_color_near(img, a.px(0.5), a.py(1.9), palette(0), 0));
  EXPECT_FALSE(has_color_near(img, a.px(0.5), a.py(2.1), palette(0), 0));
  EXPECT_TRUE(has_color_near(img, a.px(1.5), a.py(2.9), palette(0), 0));
  EXPECT_FALSE(has_color_near(img, a.px(1.5), a.py(3.1), palette(0), 0));

  // A second histogram shares the first's bins (its own bins/range are ignored) and is drawn
  // beside it: left part of each bin the first colour, right part the second.
  Figure two("two", "value", "count");
  two.histogram("a", v({0.2, 0.4, 1.2}), 2, std::pair{0.0, 2.0});
  two.histogram("b", v({0.3, 1.1, 1.3, 1.7, 5}), 7);
  two.save(tmp / "two.png");
  img = cv::imread((tmp / "two.png").string());
  a = two.plot_area();
  EXPECT_DOUBLE_EQ(a.x_max, 2);
  EXPECT_TRUE(has_color_near(img, a.px(0.3), a.py(1.5), palette(0), 0));
  EXPECT_TRUE(has_color_near(img, a.px(0.7), a.py(0.5), palette(1), 0));
  EXPECT_FALSE(has_color_near(img, a.px(0.7), a.py(1.5), palette(1), 0));
  EXPECT_TRUE(has_color_near(img, a.px(1.7), a.py(2.5), palette(1), 0));
  EXPECT_FALSE(has_color_near(img, a.px(1.7), a.py(3.2), palette(1), 0));
}

TEST(Figure, LogAxisSpacing) {
  Figure fig("log", "x", "y");
  fig.line("l", v({0, 1, 2}), v({1, 10, 100})).log_y();
  const PlotArea a = fig.plot_area();
  EXPECT_TRUE(a.log_y);
  EXPECT_LT(a.y_min, 1);
  EXPECT_GT(a.y_max, 100);
  EXPECT_NEAR(a.py(10), (a.py(1) + a.py(100)) / 2, 1e-9);
  EXPECT_TRUE(std::isnan(a.py(0)));

  // A constant on a log axis spans half a decade either side (plus the 5% margin).
  Figure c("c", "x", "y");
  c.line("c", v({0, 1}), v({5, 5})).log_y();
  EXPECT_NEAR(c.plot_area().y_min, 5 * std::pow(10.0, -0.55), 1e-9);
  EXPECT_NEAR(c.plot_area().y_max, 5 * std::pow(10.0, 0.55), 1e-9);
  // Log histograms rise from a count of 1.
  Figure h("h", "x", "n");
  h.histogram("h", v({2, 2, 2}), 5).log_y();
  EXPECT_LT(h.plot_area().y_min, 1);
  EXPECT_GT(h.plot_area().y_max, 3);
}

/// The figures of the README, kept when FVL_PLOT_DEMO_DIR is set.
TEST(Figure, ShowcaseFigures) {
  test::TempDir tmp("plot");
  Figure fde("Final displacement error against prediction horizon", "prediction horizon (frames)",
             "displacement (pixels)");
  std::vector<double> h, lin, xoe, xo;
  for (int i = 1; i <= 10; ++i) {
    h.push_back(i);
    lin.push_back(1.9 * i + 0.18 * i * i);
    xo.push_back(1.6 * i + 0.09 * i * i);
    xoe.push_back(1.4 * i + 0.05 * i * i);
  }
  fde.line("Linear", h, lin, std::nullopt, true).line("RNN-ED-XO", h, xo, std::nullopt, true);
  fde.line("RNN-ED-XOE", h, xoe, std::nullopt, true);
  fde.save(demo_path(tmp, "showcase_fde.png"));
  fde.save(demo_path(tmp, "showcase_fde.svg"));

  Figure loss("Training loss", "epoch", "smooth L1 loss");
  std::vector<double> ep, tr, va;
  for (int i = 1; i <= 60; ++i) {
    ep.push_back(i);
    tr.push_back(0.02 + 0.5 * std::exp(-i / 9.0) + 0.004 * std::sin(i * 1.7));
    va.push_back(i % 17 == 0 ? kNaN : 0.03 + 0.5 * std::exp(-i / 10.0) + 0.006 * std::cos(i * 1.3));
  }
  loss.line("train", ep, tr).line("validation", ep, va).log_y();
  loss.save(demo_path(tmp, "showcase_loss.png"));

  Figure hist("Track lengths", "frames", "tracks");
  std::vector<double> kitti, sim;
  unsigned seed = 7;
  auto rnd = [&] { return (seed = seed * 1103515245u + 12345u) / 4294967296.0; };
  for (int i = 0; i < 500; ++i) kitti.push_back(20 + 200 * rnd() * rnd());
  for (int i = 0; i < 500; ++i) sim.push_back(20 + 120 * rnd());
  hist.histogram("KITTI", kitti, 12).histogram("simulator", sim, 12);
  hist.save(demo_path(tmp, "showcase_hist.png"));

  save_table(demo_path(tmp, "showcase_table.png"), "Table II (KITTI validation), pixels",
             {"method", "FDE", "ADE", "FIOU"},
             {{"Linear", "41.23", "20.11", "0.43"},
              {"ConstAccel", "45.90", "21.60", "0.41"},
              {"RNN-ED-X", "28.65", "15.02", "0.52"},
              {"RNN-ED-XOE", "24.31", "12.77", "0.57"}});
  save_table(demo_path(tmp, "showcase_table.svg"), "Table <II> & more", {"method", "FDE"}, {{"a & b", "1.5"}});
  for (const char* n : {"showcase_fde.png", "showcase_loss.png", "showcase_hist.png", "showcase_table.png"})
    EXPECT_FALSE(cv::imread(demo_path(tmp, n).string()).empty()) << n;
  EXPECT_TRUE(well_formed_xml(read_file(demo_path(tmp, "showcase_fde.svg"))));
}

// --- tables ---------------------------------------------------------------------------------------

TEST(Table, SizedToFitAndEscaped) {
  test::TempDir tmp("plot");
  save_table(tmp / "t.png", "Results", {"method", "FDE"}, {{"Linear", "41.2"}, {"RNN-ED-XOE", "24.3"}});
  save_table(tmp / "wide.png", "Results", {"method", "FDE"},
             {{"Linear with a much longer name than the others", "41.2"}, {"RNN-ED-XOE", "24.3"}});
  const cv::Mat t = cv::imread((tmp / "t.png").string()), wide = cv::imread((tmp / "wide.png").string());
  ASSERT_FALSE(t.empty());
  ASSERT_FALSE(wide.empty());
  EXPECT_GT(wide.cols, t.cols + 150);
  EXPECT_EQ(wide.rows, t.rows);
  // One more row, a taller picture.
  save_table(tmp / "t3.png", "Results", {"method", "FDE"}, {{"a", "1"}, {"b", "2"}, {"c", "3"}});
  EXPECT_GT(cv::imread((tmp / "t3.png").string()).rows, t.rows + 20);

  save_table(tmp / "t.svg", "A & B", {"<col>"}, {{"x\"y"}, {"1", "extra column"}});
  const std::string s = read_file(tmp / "t.svg");
  EXPECT_TRUE(well_formed_xml(s));
  EXPECT_NE(s.find("A &amp; B"), std::string::npos);
  EXPECT_NE(s.find("&lt;col&gt;"), std::string::npos);
  EXPECT_NE(s.find("x&quot;y"), std::string::npos);
  EXPECT_NE(s.find("extra column"), std::string::npos);  // ragged rows widen the table
}

TEST(Table, NumericColumnsAreRightAligned) {
  test::TempDir tmp("plot");
  save_table(tmp / "t.svg", "", {"name", "value"}, {{"a", "1.5"}, {"bb", "-"}, {"c", "12.25%"}});
  const std::string s = read_file(tmp / "t.svg");
  EXPECT_NE(s.find("text-anchor=\"end\" fill=\"#222222\">12.25%</text>"), std::string::npos);
  EXPECT_NE(s.find("text-anchor=\"start\" fill=\"#222222\">bb</text>"), std::string::npos);
}

TEST(Table, EmptyTables) {
  test::TempDir tmp("plot");
  save_table(tmp / "empty.png", "Nothing", {}, {});
  save_table(tmp / "header_only.png", "", {"a", "b"}, {});
  save_table(tmp / "empty.svg", "", {}, {{}});
  EXPECT_FALSE(cv::imread((tmp / "empty.png").string()).empty());
  EXPECT_FALSE(cv::imread((tmp / "header_only.png").string()).empty());
  EXPECT_TRUE(well_formed_xml(read_file(tmp / "empty.svg")));
}

}  // namespace
}  // namespace fvl::plot

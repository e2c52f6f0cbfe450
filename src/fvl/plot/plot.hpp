#pragma once
// Pictures of results a person would rather look at than read: line charts (error against
// horizon, loss curves), histograms (dataset statistics) and tables, written as PNG (OpenCV
// rasterisation) or SVG (text), chosen by the file extension. One layout, two back ends.

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace fvl::plot {

/// RGB, 0..255.
using Color = std::array<unsigned char, 3>;
/// A qualitative palette (distinct, colour-blind-safe order); index wraps.
Color palette(std::size_t index);

/// How a line is stroked. Series beyond the palette's eight colours repeat a colour, so they
/// differ in dash instead: dash_for(i) is solid for i < 8, dashed for 8..15, dotted for 16..23,
/// and wraps after that (24 distinct styles).
enum class Dash { Solid, Dashed, Dotted };
Dash dash_for(std::size_t index);

/// Axis ticks: the multiples of the smallest "nice" step (1, 2 or 5 times a power of ten) that
/// put at most `max_ticks` (at least 2) ticks in [lo, hi], with their labels, as many decimals
/// as the step needs ("0.02", "5", "-10"; scientific such as "2e6" for very large or small values).
struct Ticks {
  double step = 0;
  std::vector<double> values;
  std::vector<std::string> labels;
};
Ticks nice_ticks(double lo, double hi, int max_ticks);

/// Where a figure draws its data: the axes rectangle in output pixels (y down) and the data
/// ranges it spans. save() draws exactly this; tests and annotators use it to find the data.
struct PlotArea {
  double left = 0, top = 0, width = 0, height = 0;
  double x_min = 0, x_max = 1, y_min = 0, y_max = 1;
  bool log_y = false;
  /// Pixel column of data x, pixel row of data y (log10 spacing when log_y).
  double px(double x) const;
  double py(double y) const;
};

class Figure {
 public:
  Figure(std::string title, std::string xlabel, std::string ylabel);

  /// A polyline through (x[i], y[i]); NaN points break the line. Colour and dash from the
  /// series' index (palette(), dash_for()) if unset.
  Figure& line(std::string label, std::vector<double> x, std::vector<double> y,
               std::optional<Color> color = std::nullopt, bool markers = false,
               std::optional<Dash> dash = std::nullopt);
  /// A histogram of `values` in `bins` equal bins over `range` (default: min..max of the values).
  /// Several histograms on one figure share the bins of the first and are drawn side by side.
  Figure& histogram(std::string label, const std::vector<double>& values, int bins,
                    std::optional<std::pair<double, double>> range = std::nullopt,
                    std::optional<Color> color = std::nullopt);
  Figure& log_y(bool on = true);
  Figure& size(int width, int height);

  /// Writes .png or .svg according to the extension (atomically); other extensions are an error.
  void save(const std::filesystem::path& path) const;

  /// The axes rectangle and data ranges save() uses (computed from the series added so far).
  PlotArea plot_area() const;

  struct Series {
    std::string label;
    std::vector<double> x, y;  // lines: points; histograms: bin left edges and counts
    Color color;
    Dash dash = Dash::Solid;
    bool markers = false, bars = false;
    double bin_width = 0;
  };

 private:
  std::string title_, xlabel_, ylabel_;
  std::vector<Series> series_;
  bool log_y_ = false;
  int width_ = 900, height_ = 560;
  std::optional<std::pair<double, double>> hist_range_;
  int hist_bins_ = 0;
};

/// A table as a picture: a title, a header row and body rows of text, columns sized to fit.
void save_table(const std::filesystem::path& path, const std::string& title,
                const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows);

}  // namespace fvl::plot

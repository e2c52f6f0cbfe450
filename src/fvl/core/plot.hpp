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

class Figure {
 public:
  Figure(std::string title, std::string xlabel, std::string ylabel);

  /// A polyline through (x[i], y[i]); NaN points break the line. Colour from the palette if unset.
  Figure& line(std::string label, std::vector<double> x, std::vector<double> y,
               std::optional<Color> color = std::nullopt, bool markers = false);
  /// A histogram of `values` in `bins` equal bins over `range` (default: min..max of the values).
  /// Several histograms on one figure share the bins of the first and are drawn side by side.
  Figure& histogram(std::string label, const std::vector<double>& values, int bins,
                    std::optional<std::pair<double, double>> range = std::nullopt,
                    std::optional<Color> color = std::nullopt);
  Figure& log_y(bool on = true);
  Figure& size(int width, int height);

  /// Writes .png or .svg according to the extension (atomically); other extensions are an error.
  void save(const std::filesystem::path& path) const;

  struct Series {
    std::string label;
    std::vector<double> x, y;  // lines: points; histograms: bin left edges and counts
    Color color;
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

#include "fvl/core/text.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <system_error>

#include <fmt/format.h>

#include "fvl/core/error.hpp"

namespace fvl {

namespace {

enum class Parsed { Number, NotANumber, NotFinite };

Parsed parse(std::string_view s, double& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);  // from_chars takes '-' only
  v = 0;
  if (s.empty()) return Parsed::NotANumber;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec == std::errc::invalid_argument || end != s.data() + s.size()) return Parsed::NotANumber;
  if (ec == std::errc::result_out_of_range || !std::isfinite(v)) return Parsed::NotFinite;
  return Parsed::Number;
}

bool integral(double v) {
  // The cast of a double beyond int's range is undefined.
  return v == std::floor(v) && std::abs(v) <= std::numeric_limits<int>::max();
}

/// The text as it appears in a message: quoted, and cut at 40 characters (a whole line of junk
/// would bury the place).
std::string quoted(std::string_view s) {
  return fmt::format("\"{}{}\"", s.substr(0, 40), s.size() > 40 ? "..." : "");
}

std::string prefix(std::string_view what, const char* sep) {
  return what.empty() ? std::string() : fmt::format("{}{}", what, sep);
}

}  // namespace

std::string lowercase(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string join_or(const std::vector<std::string>& items) {
  std::string s;
  for (std::size_t i = 0; i < items.size(); ++i) s += (i == 0 ? "" : i + 1 == items.size() ? " or " : ", ") + items[i];
  return s;
}

std::optional<double> to_number(std::string_view text) {
  double v;
  if (parse(text, v) != Parsed::Number) return std::nullopt;
  return v;
}

std::optional<int> to_integer(std::string_view text) {
  const auto v = to_number(text);
  if (!v || !integral(*v)) return std::nullopt;
  return static_cast<int>(*v);
}

double parse_number(std::string_view text, const std::string& where, std::string_view what) {
  double v;
  switch (parse(text, v)) {
    case Parsed::Number: return v;
    case Parsed::NotANumber:
      throw InputError(where, fmt::format("{}expected a number, got {}", prefix(what, ": "), quoted(text)));
    case Parsed::NotFinite: break;
  }
  throw InputError(where, fmt::format("{}is {}: {}", prefix(what, " "), std::isnan(v) ? "NaN" : "not finite", quoted(text)));
}

int parse_integer(std::string_view text, const std::string& where, std::string_view what) {
  const double v = parse_number(text, where, what);
  if (!integral(v))
    throw InputError(where, fmt::format("{}expected an integer, got {}", prefix(what, ": "), quoted(text)));
  return static_cast<int>(v);
}

}  // namespace fvl

#include "wording.hpp"

#include <algorithm>

#include "fvl/core/setting.hpp"

namespace fvl::cli {

std::string cli_wording(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  std::size_t i = 0;
  while (i < text.size()) {
    const std::size_t open = text.find(kSettingQuote, i);
    if (open == std::string_view::npos) break;
    const std::size_t close = text.find(kSettingQuote, open + 1);
    if (close == std::string_view::npos) break;
    const std::string_view inner = text.substr(open + 1, close - open - 1);
    const std::size_t eq = inner.find('=');
    const std::string_view key = inner.substr(0, eq);
    // Only a setting's name (lower case, digits, '_') is rewritten; other quoted text stays.
    const bool is_setting = !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
      return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
    });
    out.append(text.substr(i, open - i));
    if (is_setting) {
      out += "--";
      for (const char c : key) out += c == '_' ? '-' : c;
      if (eq != std::string_view::npos) {
        out += ' ';
        out.append(inner.substr(eq + 1));
      }
    } else {
      out.append(text.substr(open, close - open + 1));
    }
    i = close + 1;
  }
  out.append(text.substr(i));
  return out;
}

}  // namespace fvl::cli

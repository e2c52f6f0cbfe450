#pragma once
// How the library names a setting in its messages: by the setting's name, quoted, never by a
// program's wording for it. A program using the library puts its own in when it prints (fvl
// writes `fps` as --fps and `ego=predicted` as --ego predicted: apps/fvl/wording.hpp); another
// program may show its field names, its GUI labels, or the text as it is.
//
// The names are the concepts' short names, the same for every program: `fps`, `model`,
// `ego_model`, `out` (the folder written), `resume`, `overwrite`.

#include <string>
#include <string_view>

namespace fvl {

/// The quote around a setting's name in a message.
inline constexpr char kSettingQuote = '`';

/// "`key`", or with the value at fault or wanted "`key=value`" (e.g. setting("ego", "predicted")),
/// for an error's place (InputError's `where`) or inside its message.
inline std::string setting(std::string_view key, std::string_view value = {}) {
  std::string s(1, kSettingQuote);
  s += key;
  if (!value.empty()) {
    s += '=';
    s += value;
  }
  s += kSettingQuote;
  return s;
}

}  // namespace fvl

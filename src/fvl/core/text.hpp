#pragma once
// The one number parser and lower-casing every reader uses. Numbers are read with
// std::from_chars: the whole token, never locale-dependent (std::stod follows LC_NUMERIC, so a
// German locale would read "1.5" as 1), and only finite values.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fvl {

/// `s` in ASCII lower case (file extensions, option values, column names).
std::string lowercase(std::string s);

/// A list in prose, for messages: "a", "a or b", "a, b or c".
std::string join_or(const std::vector<std::string>& items);

/// The finite number that is the whole of `text` (an optional sign, decimal or scientific), or
/// nullopt: empty, anything before or after the number, NaN, infinite or beyond double's range.
std::optional<double> to_number(std::string_view text);
/// As to_number(), and also nullopt when the number is fractional or outside int's range.
/// "3", "+3", "3.0" and "3e0" are all 3.
std::optional<int> to_integer(std::string_view text);

/// As to_number(), but bad text is an InputError at `where` naming `what`, the field ("field 3
/// (x)", or empty): `field 3 (x): expected a number, got "1O"`, `field 4 (y) is not finite: "inf"` (or "is NaN").
double parse_number(std::string_view text, const std::string& where, std::string_view what = {});
/// As to_integer(), with parse_number()'s errors and `...: expected an integer, got "1.5"`.
int parse_integer(std::string_view text, const std::string& where, std::string_view what = {});

}  // namespace fvl

#pragma once
// The library names the settings it complains about as settings (core/error.hpp: setting(),
// "`ego_model`", "`ego=predicted`"), never as command-line flags; fvl puts its own wording in
// when it prints: `ego_model` -> --ego-model, `ego=predicted` -> --ego predicted.

#include <string>
#include <string_view>

namespace fvl::cli {

/// `text` with every setting the library named (core/error.hpp) written as fvl's flag.
std::string cli_wording(std::string_view text);

}  // namespace fvl::cli

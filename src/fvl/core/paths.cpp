#include "fvl/core/paths.hpp"

namespace fvl {

std::filesystem::path shared_dir() { return std::filesystem::path(FVL_SHARED_DIR); }

}  // namespace fvl

#include "fvl/core/paths.hpp"

namespace fvl {

std::filesystem::path shared_dir() { return std::filesystem::path(FVL_SHARED_DIR); }

std::filesystem::path default_detector_model() { return shared_dir() / "models" / "yolox-nano" / "yolox_nano.onnx"; }

}  // namespace fvl

#include "fvl/models/precision.hpp"

#include "fvl/core/error.hpp"
#include "fvl/core/text.hpp"
#include "fvl/kernels/gemm.hpp"

namespace fvl {

kernels::Precision parse_precision(const std::string& text, const std::string& where) {
  const std::string l = lowercase(text);
  if (l == "fp32") return kernels::Precision::Fp32;
  if (l == "bf16") return kernels::Precision::Bf16;
  throw InputError(where, "unknown precision '" + text + "' (expected fp32 or bf16)");
}

std::string precision_summary(kernels::Precision asked) {
  if (asked == kernels::Precision::Fp32) return "fp32";
  if (kernels::effective(asked) == asked) return "bf16 (AVX512-BF16 kernels, fp32 accumulation)";
  return kernels::bf16_supported() ? "bf16 asked, fp32 kernels run (the bf16 kernels are switched off)"
                                   : "bf16 asked, fp32 kernels run (no AVX512-BF16 here, or FVL_NO_AVX512_BF16=1)";
}

}  // namespace fvl

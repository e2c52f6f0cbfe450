#pragma once
// The precision setting of the learned models (`precision`: fp32 or bf16; kernels/gemm.hpp says
// what bf16 computes), as training, evaluation and prediction take and report it.

#include <string>

#include "fvl/kernels/precision.hpp"

namespace fvl {

/// "fp32" or "bf16" (any case); an InputError naming `where` otherwise.
kernels::Precision parse_precision(const std::string& text, const std::string& where);

/// What runs for `asked` on this machine, for a summary line: "fp32", "bf16 (AVX512-BF16
/// kernels, fp32 accumulation)", or "bf16 asked, fp32 kernels run (...)" where the CPU has no
/// AVX512-BF16 (or FVL_NO_AVX512_BF16=1, or the kernels are switched off).
std::string precision_summary(kernels::Precision asked);

}  // namespace fvl

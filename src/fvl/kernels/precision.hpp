#pragma once
// The operands of the kernels' matrix products (gemm.hpp): fp32, or bf16 with fp32 accumulation.
// Apart from gemm.hpp so that interfaces can name it without including libtorch.

#include <string>

namespace fvl::kernels {

enum class Precision { Fp32, Bf16 };

/// "fp32", "bf16".
inline std::string to_string(Precision p) { return p == Precision::Bf16 ? "bf16" : "fp32"; }

}  // namespace fvl::kernels

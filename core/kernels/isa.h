// Instruction-set selection for the SIMD kernels.
//
// Every kernel family is compiled three times (cmake/MultiIsa.cmake): scalar (x86-64 baseline),
// AVX2+FMA and AVX-512. At run time the best level the CPU supports is used, unless the
// environment variable MOREFLOW_ISA=scalar|avx2|avx512 asks for a lower one (a higher one than
// the CPU has is refused with a warning). Tests switch levels with set_isa_for_testing().
#pragma once
#include <string>
#include <vector>

namespace mf {

enum class Isa : int { Scalar = 0, Avx2 = 1, Avx512 = 2 };

// The level kernels dispatch to now.
Isa active_isa();
// The best level this CPU supports (cpuid + OS xsave state).
Isa cpu_max_isa();
// True when the CPU reports AVX512_BF16 (cpuid leaf 7 subleaf 1, EAX bit 5) and the OS saves the
// ZMM state with AVX-512 F/DQ/BW/VL present (the bf16 GEMM kernels, core/kernels/bf16_gemm.cpp).
bool cpu_has_avx512_bf16();
// "scalar", "avx2", "avx512".
const char* isa_name(Isa isa);
// Parses a name as above; throws std::invalid_argument naming the accepted values.
Isa parse_isa(const std::string& name);
// All levels this CPU can run, lowest first (for tests that cover every path).
std::vector<Isa> available_isas();
// Forces a level (must be <= cpu_max_isa(), else throws). Not thread-safe: tests only.
void set_isa_for_testing(Isa isa);

// Of a kernel family's three per-ISA copies (a table or a function), the one that `isa` runs.
template <class T>
const T& per_isa(Isa isa, const T& scalar, const T& avx2, const T& avx512) {
  switch (isa) {
    case Isa::Avx512: return avx512;
    case Isa::Avx2: return avx2;
    case Isa::Scalar: break;
  }
  return scalar;
}

}  // namespace mf

// Run-time ISA detection and the MOREFLOW_ISA override (see isa.h).
#include "core/kernels/isa.h"

#include <cpuid.h>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace mf {
namespace {

unsigned long long read_xcr0() {
  unsigned int lo, hi;
  __asm__ volatile("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  return (static_cast<unsigned long long>(hi) << 32) | lo;
}

Isa detect_cpu_max_isa() {
  unsigned int eax, ebx, ecx, edx;
  if (!__get_cpuid(1, &eax, &ebx, &ecx, &edx)) return Isa::Scalar;
  const bool osxsave = ecx & (1u << 27);
  const bool fma = ecx & (1u << 12);
  const bool avx = ecx & (1u << 28);
  if (!osxsave || !avx || !fma) return Isa::Scalar;
  const unsigned long long xcr0 = read_xcr0();
  const bool ymm_state = (xcr0 & 0x6) == 0x6;
  const bool zmm_state = (xcr0 & 0xe6) == 0xe6;
  if (!ymm_state) return Isa::Scalar;
  if (!__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx)) return Isa::Scalar;
  const bool avx2 = ebx & (1u << 5);
  const bool avx512f = ebx & (1u << 16);
  const bool avx512dq = ebx & (1u << 17);
  const bool avx512bw = ebx & (1u << 30);
  const bool avx512vl = ebx & (1u << 31);
  if (!avx2) return Isa::Scalar;
  if (zmm_state && avx512f && avx512dq && avx512bw && avx512vl) return Isa::Avx512;
  return Isa::Avx2;
}

Isa initial_isa() {
  const Isa max = detect_cpu_max_isa();
  const char* env = std::getenv("MOREFLOW_ISA");
  if (env == nullptr || *env == '\0') return max;
  Isa wanted;
  try {
    wanted = parse_isa(env);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "moreflow: ignoring MOREFLOW_ISA: %s\n", e.what());
    return max;
  }
  if (static_cast<int>(wanted) > static_cast<int>(max)) {
    std::fprintf(stderr, "moreflow: MOREFLOW_ISA=%s is not supported by this CPU; using %s\n", env,
                 isa_name(max));
    return max;
  }
  return wanted;
}

Isa& active_isa_ref() {
  static Isa isa = initial_isa();
  return isa;
}

}  // namespace

Isa cpu_max_isa() {
  static const Isa isa = detect_cpu_max_isa();
  return isa;
}

Isa active_isa() { return active_isa_ref(); }

bool cpu_has_avx512_bf16() {
  static const bool has = [] {
    if (cpu_max_isa() != Isa::Avx512) return false;  // ZMM state and AVX-512 F/DQ/BW/VL checked there
    unsigned int eax, ebx, ecx, edx;
    if (!__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx) || eax < 1) return false;  // max subleaf
    if (!__get_cpuid_count(7, 1, &eax, &ebx, &ecx, &edx)) return false;
    return (eax & (1u << 5)) != 0;
  }();
  return has;
}

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::Scalar: return "scalar";
    case Isa::Avx2: return "avx2";
    case Isa::Avx512: return "avx512";
  }
  return "unknown";
}

Isa parse_isa(const std::string& name) {
  if (name == "scalar") return Isa::Scalar;
  if (name == "avx2") return Isa::Avx2;
  if (name == "avx512") return Isa::Avx512;
  throw std::invalid_argument("unknown kernel set '" + name + "' (expected scalar, avx2 or avx512)");
}

std::vector<Isa> available_isas() {
  std::vector<Isa> out;
  for (int i = 0; i <= static_cast<int>(cpu_max_isa()); ++i) out.push_back(static_cast<Isa>(i));
  return out;
}

void set_isa_for_testing(Isa isa) {
  if (static_cast<int>(isa) > static_cast<int>(cpu_max_isa()))
    throw std::invalid_argument(std::string("set_isa_for_testing: CPU lacks ") + isa_name(isa));
  active_isa_ref() = isa;
}

}  // namespace mf

// The AdamW element update as a multi-ISA kernel: the constants struct and the three compiled
// copies (nn/kernels/isa_adamw.cpp built by mf_add_multi_isa_sources). Plain declarations and a
// POD struct only, so the per-ISA translation units may include it (cmake/MultiIsa.cmake rule:
// no inline functions or templates that the linker could merge across ISA copies).
#pragma once
#include <cstdint>

namespace mf {

// The scalar constants of one AdamW step, computed in double and rounded to float once.
struct AdamWConstants {
  float decay;                  // 1 - lr*wd
  float beta1, one_minus_beta1;
  float beta2, one_minus_beta2;
  float bias_correction2_sqrt;  // sqrt(1 - b2^t)
  float eps;
  float neg_step_size;          // -lr / (1 - b1^t)
};

#define MF_ADAMW_KERNEL_DECL(ns)                                                                 \
  namespace ns {                                                                                 \
  void adamw_update_kernel(float* param, float* exp_avg, float* exp_avg_sq, const float* grad, \
                           int64_t n, const AdamWConstants& c);                                  \
  }
MF_ADAMW_KERNEL_DECL(isa_scalar)
MF_ADAMW_KERNEL_DECL(isa_avx2)
MF_ADAMW_KERNEL_DECL(isa_avx512)
#undef MF_ADAMW_KERNEL_DECL

}  // namespace mf

// AdamW element update, one body over the simd.h vector type (compiled for scalar, AVX2 and
// AVX-512; see nn/kernels/adamw_kernel.h). The operation order follows torch 1.13's
// _single_tensor_adamw on CPU:
//   p = p*decay;  m = b1*m + (1-b1)*g;  v = b2*v + ((1-b2)*g)*g
//   p = p + (neg_step*m) / (sqrt(v)/sqrt(1-b2^t) + eps)
// The vector body fuses the first-moment multiply-add (as torch's vectorised add_ does); the
// scalar copy cannot fuse (baseline x86-64 has no FMA), so the two differ in the last bit.
#include <cstdint>

// GCC 12 warns falsely about _mm512_undefined_ps() inside _mm512_sqrt_ps (GCC PR 105593, fixed
// in GCC 13); the warning is silenced for this file only.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include "core/kernels/simd.h"
#include "nn/kernels/adamw_kernel.h"

namespace mf::MF_ISA_NS {

// param[n], exp_avg[n], exp_avg_sq[n] updated in place; grad[n] read.
void adamw_update_kernel(float* param, float* exp_avg, float* exp_avg_sq, const float* grad, int64_t n,
                         const AdamWConstants& c) {
  const vf decay = vset1(c.decay), b1 = vset1(c.beta1), omb1 = vset1(c.one_minus_beta1);
  const vf b2 = vset1(c.beta2), omb2 = vset1(c.one_minus_beta2);
  const vf bc2 = vset1(c.bias_correction2_sqrt), eps = vset1(c.eps), neg_step = vset1(c.neg_step_size);
  int64_t i = 0;
  for (; i + kVecWidth <= n; i += kVecWidth) {
    const vf g = vload(grad + i);
    const vf p = vmul(vload(param + i), decay);
    const vf m = vfmadd(g, omb1, vmul(vload(exp_avg + i), b1));
    const vf v = vadd(vmul(vload(exp_avg_sq + i), b2), vmul(vmul(omb2, g), g));
    const vf denom = vadd(vdiv(vsqrt(v), bc2), eps);
    vstore(exp_avg + i, m);
    vstore(exp_avg_sq + i, v);
    vstore(param + i, vadd(p, vdiv(vmul(neg_step, m), denom)));
  }
  for (; i < n; ++i) {
    const float g = grad[i];
    const float p = param[i] * c.decay;
    const float m = g * c.one_minus_beta1 + exp_avg[i] * c.beta1;
    const float v = exp_avg_sq[i] * c.beta2 + (c.one_minus_beta2 * g) * g;
    const float denom = std::sqrt(v) / c.bias_correction2_sqrt + c.eps;
    exp_avg[i] = m;
    exp_avg_sq[i] = v;
    param[i] = p + (c.neg_step_size * m) / denom;
  }
}

}  // namespace mf::MF_ISA_NS

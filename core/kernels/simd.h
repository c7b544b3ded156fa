// The one place where intrinsics live: a float vector type `vf` of width kVecWidth mapped onto
// AVX-512 (16 lanes), AVX2+FMA (8 lanes) or plain scalar (1 lane), chosen by the compiler flags
// of the translation unit (see cmake/MultiIsa.cmake; MF_ISA_LEVEL says which copy this is).
//
// Kernels write one body over these helpers and finish with a scalar tail loop:
//   int64_t i = 0;
//   for (; i + kVecWidth <= n; i += kVecWidth) vstore(y + i, vadd(vload(x + i), vload(y + i)));
//   for (; i < n; ++i) y[i] += x[i];
// Horizontal reductions (vreduce_add) add lanes in a fixed order, so results do not depend on
// thread counts; they do differ between ISA levels in the last bits (different summation trees).
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>

#if MF_ISA_LEVEL >= 1
// GCC 12 warns "__Y may be used uninitialized" inside its own AVX-512 headers (GCC bug 105593):
// a false positive, silenced for the kernel translation units that include this header.
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#endif

#ifndef MF_ISA_NS
#error "simd.h is for kernel sources compiled through mf_add_multi_isa_sources()"
#endif

namespace mf::MF_ISA_NS {

#if MF_ISA_LEVEL == 2
constexpr int kVecWidth = 16;
using vf = __m512;
inline vf vload(const float* p) { return _mm512_loadu_ps(p); }
inline void vstore(float* p, vf v) { _mm512_storeu_ps(p, v); }
inline vf vset1(float x) { return _mm512_set1_ps(x); }
inline vf vzero() { return _mm512_setzero_ps(); }
inline vf vadd(vf a, vf b) { return _mm512_add_ps(a, b); }
inline vf vsub(vf a, vf b) { return _mm512_sub_ps(a, b); }
inline vf vmul(vf a, vf b) { return _mm512_mul_ps(a, b); }
inline vf vdiv(vf a, vf b) { return _mm512_div_ps(a, b); }
inline vf vmax(vf a, vf b) { return _mm512_max_ps(a, b); }
inline vf vmin(vf a, vf b) { return _mm512_min_ps(a, b); }
// a*b + c
inline vf vfmadd(vf a, vf b, vf c) { return _mm512_fmadd_ps(a, b, c); }
// c - a*b
inline vf vfnmadd(vf a, vf b, vf c) { return _mm512_fnmadd_ps(a, b, c); }
inline vf vsqrt(vf a) { return _mm512_sqrt_ps(a); }
inline vf vabs(vf a) { return _mm512_abs_ps(a); }
// 1 where a > b else 0 (as floats)
inline vf vgt_mask(vf a, vf b) {
  return _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(a, b, _CMP_GT_OQ), _mm512_set1_ps(1.0f));
}
inline float vreduce_add(vf v) {
  // Fixed tree: 16 -> 8 -> 4 -> 2 -> 1.
  __m256 lo = _mm512_castps512_ps256(v);
  __m256 hi = _mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(v), 1));
  __m256 s8 = _mm256_add_ps(lo, hi);
  __m128 s4 = _mm_add_ps(_mm256_castps256_ps128(s8), _mm256_extractf128_ps(s8, 1));
  __m128 s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
  __m128 s1 = _mm_add_ss(s2, _mm_shuffle_ps(s2, s2, 1));
  return _mm_cvtss_f32(s1);
}
inline float vreduce_max(vf v) { return _mm512_reduce_max_ps(v); }
// Converts the float lanes to int32 by truncation and back; used by vexp.
inline vf vround_nearest(vf a) { return _mm512_roundscale_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
inline vf vscale_pow2(vf a, vf n) { return _mm512_scalef_ps(a, n); }

#elif MF_ISA_LEVEL == 1
constexpr int kVecWidth = 8;
using vf = __m256;
inline vf vload(const float* p) { return _mm256_loadu_ps(p); }
inline void vstore(float* p, vf v) { _mm256_storeu_ps(p, v); }
inline vf vset1(float x) { return _mm256_set1_ps(x); }
inline vf vzero() { return _mm256_setzero_ps(); }
inline vf vadd(vf a, vf b) { return _mm256_add_ps(a, b); }
inline vf vsub(vf a, vf b) { return _mm256_sub_ps(a, b); }
inline vf vmul(vf a, vf b) { return _mm256_mul_ps(a, b); }
inline vf vdiv(vf a, vf b) { return _mm256_div_ps(a, b); }
inline vf vmax(vf a, vf b) { return _mm256_max_ps(a, b); }
inline vf vmin(vf a, vf b) { return _mm256_min_ps(a, b); }
inline vf vfmadd(vf a, vf b, vf c) { return _mm256_fmadd_ps(a, b, c); }
inline vf vfnmadd(vf a, vf b, vf c) { return _mm256_fnmadd_ps(a, b, c); }
inline vf vsqrt(vf a) { return _mm256_sqrt_ps(a); }
inline vf vabs(vf a) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a); }
inline vf vgt_mask(vf a, vf b) {
  return _mm256_and_ps(_mm256_cmp_ps(a, b, _CMP_GT_OQ), _mm256_set1_ps(1.0f));
}
inline float vreduce_add(vf v) {
  // Fixed tree: 8 -> 4 -> 2 -> 1.
  __m128 s4 = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  __m128 s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
  __m128 s1 = _mm_add_ss(s2, _mm_shuffle_ps(s2, s2, 1));
  return _mm_cvtss_f32(s1);
}
inline float vreduce_max(vf v) {
  __m128 m4 = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  __m128 m2 = _mm_max_ps(m4, _mm_movehl_ps(m4, m4));
  __m128 m1 = _mm_max_ss(m2, _mm_shuffle_ps(m2, m2, 1));
  return _mm_cvtss_f32(m1);
}
inline vf vround_nearest(vf a) { return _mm256_round_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
// a * 2^n for integral-valued n in [-126, 127]
inline vf vscale_pow2(vf a, vf n) {
  __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(a, _mm256_castsi256_ps(e));
}

#else
constexpr int kVecWidth = 1;
using vf = float;
inline vf vload(const float* p) { return *p; }
inline void vstore(float* p, vf v) { *p = v; }
inline vf vset1(float x) { return x; }
inline vf vzero() { return 0.0f; }
inline vf vadd(vf a, vf b) { return a + b; }
inline vf vsub(vf a, vf b) { return a - b; }
inline vf vmul(vf a, vf b) { return a * b; }
inline vf vdiv(vf a, vf b) { return a / b; }
inline vf vmax(vf a, vf b) { return a > b ? a : b; }
inline vf vmin(vf a, vf b) { return a < b ? a : b; }
inline vf vfmadd(vf a, vf b, vf c) { return a * b + c; }
inline vf vfnmadd(vf a, vf b, vf c) { return c - a * b; }
inline vf vsqrt(vf a) { return std::sqrt(a); }
inline vf vabs(vf a) { return std::fabs(a); }
inline vf vgt_mask(vf a, vf b) { return a > b ? 1.0f : 0.0f; }
inline float vreduce_add(vf v) { return v; }
inline float vreduce_max(vf v) { return v; }
inline vf vround_nearest(vf a) { return std::nearbyint(a); }
// A NaN lane stays NaN without the cast (converting NaN to int is undefined behaviour; clang's
// UBSan flags it). Finite n are integral and within [-126, 128] here (vexp clamps x).
inline vf vscale_pow2(vf a, vf n) { return n == n ? std::ldexp(a, static_cast<int>(n)) : a + n; }
#endif

// exp(x) for float lanes: range reduction x = n ln2 + r, |r| <= ln2/2, then a degree-6
// polynomial for e^r (Cephes expf coefficients), relative error ~2 ulp; inputs are clamped to
// [-87.3, 88.7] so the result stays finite and normal.
inline vf vexp(vf x) {
  // Operand order keeps NaN lanes NaN (max/min return their second operand on NaN).
  x = vmin(vset1(88.7f), vmax(vset1(-87.3f), x));
  const vf n = vround_nearest(vmul(x, vset1(1.44269504088896341f)));
  vf r = vfnmadd(n, vset1(0.693359375f), x);
  r = vfnmadd(n, vset1(-2.12194440e-4f), r);
  vf p = vset1(1.9875691500e-4f);
  p = vfmadd(p, r, vset1(1.3981999507e-3f));
  p = vfmadd(p, r, vset1(8.3334519073e-3f));
  p = vfmadd(p, r, vset1(4.1665795894e-2f));
  p = vfmadd(p, r, vset1(1.6666665459e-1f));
  p = vfmadd(p, r, vset1(5.0000001201e-1f));
  const vf r2 = vmul(r, r);
  p = vfmadd(p, r2, vadd(r, vset1(1.0f)));
  return vscale_pow2(p, n);
}

template <class T>
inline T kmin(T a, T b) { return a < b ? a : b; }
template <class T>
inline T kmax(T a, T b) { return a > b ? a : b; }

}  // namespace mf::MF_ISA_NS

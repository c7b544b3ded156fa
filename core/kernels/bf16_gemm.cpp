// The bf16 GEMM kernel set: bfloat16 operands, fp32 accumulation with vdpbf16ps (AVX512_BF16).
// Compiled once, in this translation unit only, with -mavx512bf16 (core/CMakeLists.txt), into
// mf::isa_avx512bf16; the driver (gemm_dispatch.cpp) calls it only when bf16_gemm_available().
//
//   pack_a / pack_b   convert a block of op(A) / op(B) to bf16 (vcvtneps2bf16: round to nearest
//                     even, denormals to zero) into zero-padded micro-panels that pair
//                     consecutive k: one 32-bit word = (x[k even], x[k odd]), the operand layout
//                     of vdpbf16ps
//   macro_kernel      14 x 32 register tiles (28 zmm accumulators, as the fp32 AVX-512 kernel),
//                     one vdpbf16ps per accumulator per k pair (32 multiply-adds), alpha / beta /
//                     bias / ReLU in fp32 in the store
//
// Per C element the sum is: for each K block (fixed by K and KC, not by threads), pairs in
// ascending order, each pair as vdpbf16ps does it (acc += a[k+1] b[k+1], then acc += a[k] b[k];
// a product of two bf16 is exact in fp32, so each step rounds once), then C = alpha*acc + beta*C
// with beta = 1 after the first block. Row panels shorter than MR run the same code on fewer rows
// and edge columns the same code with masked C loads and stores, so the split of rows or columns
// between threads never changes a bit.
//
// Intrinsics are used directly here (simd.h maps the three multi-ISA copies; this file is a
// fourth, single-ISA copy). Only <immintrin.h>, <cstdint>, <cstring> and gemm.h (for the table
// type) are included, so no inline function of another header is emitted with these flags.
#include <immintrin.h>

#include <cstdint>
#include <cstring>

#include "core/kernels/gemm.h"

#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ < 13
#pragma GCC diagnostic ignored "-Wuninitialized"  // GCC bug 105593, see isa_gemm.cpp
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace mf::isa_avx512bf16 {
namespace {

constexpr int MR = 14, NV = 2, W = 16;
constexpr int NR = NV * W;
// Cache blocks (elements). KC = 512 as the fp32 AVX-512 set: the B micro-panel is 512 x 32 x 2 B
// = 32 KB (fits Zen 5's 48 KB L1), the A block 224 x 512 x 2 B = 224 KB. Not re-tuned.
constexpr int64_t MC = 224, KC = 512, NC = 4096;

inline int64_t kmin(int64_t a, int64_t b) { return a < b ? a : b; }
inline __mmask16 lanes(int64_t n) {  // the low min(max(n, 0), 16) lanes
  return n >= 16 ? static_cast<__mmask16>(0xFFFF) : n <= 0 ? 0 : static_cast<__mmask16>((1u << n) - 1);
}

// 16 floats -> 16 bf16 bits in the low 16 of 32 bits of each int32 lane.
inline __m512i to_bf16_lanes(__m512 x) {
  return _mm512_cvtepu16_epi32((__m256i)_mm512_cvtneps_pbh(x));
}
// Lane i = (bf16(even[i]), bf16(odd[i])) as one 32-bit word: the vdpbf16ps operand of a k pair.
inline __m512i pair_words(__m512 even, __m512 odd) {
  return _mm512_or_si512(to_bf16_lanes(even), _mm512_slli_epi32(to_bf16_lanes(odd), 16));
}

// Packs op(A)[0:mc, 0:kc] into ceil(mc/MR) panels [kp][MR] of 32-bit pair words (kp = ceil(kc/2)),
// rows past mc and the odd-kc pad zero. op(A)[i, k] = trans_a ? A[k*lda + i] : A[i*lda + k].
void pack_a(bool trans_a, const float* A, int64_t lda, int64_t mc, int64_t kc, uint16_t* pa16) {
  uint32_t* pa = reinterpret_cast<uint32_t*>(pa16);
  const int64_t kp = (kc + 1) / 2;
  for (int64_t p = 0; p < mc; p += MR) {
    const int64_t mr = kmin(MR, mc - p);
    uint32_t* dst = pa + (p / MR) * kp * MR;
    if (trans_a) {
      // Stored [K, M]: the MR rows of a k are contiguous; two k rows make one pair word per row.
      const __mmask16 m = lanes(mr), mstore = lanes(MR);
      for (int64_t q = 0; q < kp; ++q) {
        const int64_t k = 2 * q;
        const __m512 even = _mm512_maskz_loadu_ps(m, A + k * lda + p);
        const __m512 odd = k + 1 < kc ? _mm512_maskz_loadu_ps(m, A + (k + 1) * lda + p) : _mm512_setzero_ps();
        _mm512_mask_storeu_epi32(dst + q * MR, mstore, pair_words(even, odd));
      }
      continue;
    }
    // Stored [M, K]: each row along k, 16 k (8 pair words) per conversion, written MR apart.
    for (int64_t r = 0; r < MR; ++r) {
      if (r >= mr) {
        for (int64_t q = 0; q < kp; ++q) dst[q * MR + r] = 0;
        continue;
      }
      const float* src = A + (p + r) * lda;
      for (int64_t k0 = 0; k0 < kc; k0 += 16) {
        const __m512 x = _mm512_maskz_loadu_ps(lanes(kc - k0), src + k0);
        alignas(32) uint32_t words[8];
        _mm256_store_si256(reinterpret_cast<__m256i*>(words), (__m256i)_mm512_cvtneps_pbh(x));
        const int64_t nq = kmin(8, kp - k0 / 2);
        for (int64_t t = 0; t < nq; ++t) dst[(k0 / 2 + t) * MR + r] = words[t];
      }
    }
  }
}

// Packs op(B)[0:kc, 0:nc] into ceil(nc/NR) panels [kp][NR] of pair words, columns past nc and the
// odd-kc pad zero. op(B)[k, j] = trans_b ? B[j*ldb + k] : B[k*ldb + j].
void pack_b(bool trans_b, const float* B, int64_t ldb, int64_t kc, int64_t nc, uint16_t* pb16) {
  uint32_t* pb = reinterpret_cast<uint32_t*>(pb16);
  const int64_t kp = (kc + 1) / 2;
  for (int64_t q0 = 0; q0 < nc; q0 += NR) {
    const int64_t nr = kmin(NR, nc - q0);
    uint32_t* dst = pb + (q0 / NR) * kp * NR;
    if (!trans_b) {
      // Stored [K, N]: two k rows, 16 columns per conversion.
      for (int64_t q = 0; q < kp; ++q) {
        const int64_t k = 2 * q;
        for (int v = 0; v < NV; ++v) {
          const __mmask16 m = lanes(nr - v * W);
          const float* src = B + k * ldb + q0 + v * W;
          const __m512 even = _mm512_maskz_loadu_ps(m, src);
          const __m512 odd = k + 1 < kc ? _mm512_maskz_loadu_ps(m, src + ldb) : _mm512_setzero_ps();
          _mm512_storeu_si512(dst + q * NR + v * W, pair_words(even, odd));
        }
      }
      continue;
    }
    // Stored [N, K]: each column's k run is contiguous and converts straight into pair words.
    for (int64_t j = 0; j < NR; ++j) {
      if (j >= nr) {
        for (int64_t q = 0; q < kp; ++q) dst[q * NR + j] = 0;
        continue;
      }
      const float* src = B + (q0 + j) * ldb;
      for (int64_t k0 = 0; k0 < kc; k0 += 16) {
        const __m512 x = _mm512_maskz_loadu_ps(lanes(kc - k0), src + k0);
        alignas(32) uint32_t words[8];
        _mm256_store_si256(reinterpret_cast<__m256i*>(words), (__m256i)_mm512_cvtneps_pbh(x));
        const int64_t nq = kmin(8, kp - k0 / 2);
        for (int64_t t = 0; t < nq; ++t) dst[(k0 / 2 + t) * NR + j] = words[t];
      }
    }
  }
}

// One tile row vector: c[0:16 masked] = epi(alpha*acc + beta*c + bias), beta == 0 not reading c.
inline void store_lane(__m512 acc, float* c, __mmask16 m, __m512 valpha, float beta, __m512 vbeta,
                       const float* bias, bool relu) {
  __m512 r = _mm512_mul_ps(valpha, acc);
  if (beta == 1.0f) r = _mm512_add_ps(r, _mm512_maskz_loadu_ps(m, c));
  else if (beta != 0.0f) r = _mm512_fmadd_ps(vbeta, _mm512_maskz_loadu_ps(m, c), r);
  if (bias) r = _mm512_add_ps(r, _mm512_maskz_loadu_ps(m, bias));
  if (relu) r = _mm512_max_ps(r, _mm512_setzero_ps());
  _mm512_mask_storeu_ps(c, m, r);
}

// C[0:R, 0:nr] = epi(alpha * sum_q a[q, 0:R]^T . b[q, 0:NR] + beta*C), R <= MR rows, nr <= NR
// columns (masked). a: [kp][MR] pair words, b: [kp][NR] pair words.
template <int R>
inline void micro_kernel_rows(int64_t kp, const uint32_t* __restrict a, const uint32_t* __restrict b,
                              float* __restrict c, int64_t ldc, int64_t nr, float alpha, float beta,
                              const float* bias, bool relu) {
  __m512 acc[R][NV];
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i)
#pragma GCC unroll 2
    for (int v = 0; v < NV; ++v) acc[i][v] = _mm512_setzero_ps();
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i) {
    __builtin_prefetch(c + i * ldc, 1, 3);
    __builtin_prefetch(c + i * ldc + NR - 1, 1, 3);
  }
#pragma GCC unroll 2
  for (int64_t q = 0; q < kp; ++q) {
    __m512bh bv[NV];
#pragma GCC unroll 2
    for (int v = 0; v < NV; ++v) bv[v] = (__m512bh)_mm512_loadu_si512(b + v * W);
#pragma GCC unroll 16
    for (int i = 0; i < R; ++i) {
      const __m512bh ai = (__m512bh)_mm512_set1_epi32(static_cast<int>(a[i]));
#pragma GCC unroll 2
      for (int v = 0; v < NV; ++v) acc[i][v] = _mm512_dpbf16_ps(acc[i][v], ai, bv[v]);
    }
    a += MR;
    b += NR;
  }
  const __m512 valpha = _mm512_set1_ps(alpha), vbeta = _mm512_set1_ps(beta);
  const __mmask16 m[NV] = {lanes(nr), lanes(nr - W)};
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i)
#pragma GCC unroll 2
    for (int v = 0; v < NV; ++v)
      if (m[v]) store_lane(acc[i][v], c + i * ldc + v * W, m[v], valpha, beta, vbeta, bias ? bias + v * W : nullptr, relu);
}

template <int R>
void micro_kernel_first_rows(int mr, int64_t kp, const uint32_t* a, const uint32_t* b, float* c, int64_t ldc,
                             int64_t nr, float alpha, float beta, const float* bias, bool relu) {
  if (mr == R) micro_kernel_rows<R>(kp, a, b, c, ldc, nr, alpha, beta, bias, relu);
  else if constexpr (R > 1) micro_kernel_first_rows<R - 1>(mr, kp, a, b, c, ldc, nr, alpha, beta, bias, relu);
}

// C[0:mc, 0:nc] = epi(alpha * Apacked Bpacked + beta*C); bias [nc] or null. Column panels outer
// (one B micro-panel stays in L1 while the A block streams from L2), as the fp32 kernel.
void macro_kernel(int64_t mc, int64_t nc, int64_t kc, const uint16_t* pa16, const uint16_t* pb16, float* C,
                  int64_t ldc, float alpha, float beta, const float* bias, int relu) {
  const uint32_t* pa = reinterpret_cast<const uint32_t*>(pa16);
  const uint32_t* pb = reinterpret_cast<const uint32_t*>(pb16);
  const int64_t kp = (kc + 1) / 2;
  for (int64_t jr = 0; jr < nc; jr += NR) {
    const int64_t nr = kmin(NR, nc - jr);
    const uint32_t* b = pb + (jr / NR) * kp * NR;
    const float* bias_j = bias ? bias + jr : nullptr;
    for (int64_t ir = 0; ir < mc; ir += MR) {
      const int64_t mr = kmin(MR, mc - ir);
      const uint32_t* a = pa + (ir / MR) * kp * MR;
      float* c = C + ir * ldc + jr;
      if (mr == MR) micro_kernel_rows<MR>(kp, a, b, c, ldc, nr, alpha, beta, bias_j, relu != 0);
      else micro_kernel_first_rows<MR>(static_cast<int>(mr), kp, a, b, c, ldc, nr, alpha, beta, bias_j, relu != 0);
    }
  }
}

void convert(const float* x, int64_t n, uint16_t* y) {
  int64_t i = 0;
  for (; i < n; i += 16) {
    const __mmask16 m = lanes(n - i);
    _mm256_mask_storeu_epi16(y + i, m, (__m256i)_mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(m, x + i)));
  }
}

// iterations x 12 independent vdpbf16ps chains; flops = 2 per bf16 pair product-add, i.e. 4 per
// fp32 lane per instruction. Inputs (1, 1) and (0, 0) keep the accumulators constant. Named
// variables, as fma_peak in isa_gemm.cpp: an array of accumulators was kept on the stack by GCC 12
// (a third of the rate).
int64_t dot_peak(int64_t iterations, float* sink) {
  const __m512bh x = (__m512bh)_mm512_set1_epi32(0x3F803F80);  // (1.0, 1.0)
  const __m512bh y = (__m512bh)_mm512_setzero_si512();         // (0, 0): a stays a
  __m512 a0 = _mm512_set1_ps(0.1f), a1 = _mm512_set1_ps(0.2f), a2 = _mm512_set1_ps(0.3f),
         a3 = _mm512_set1_ps(0.4f), a4 = _mm512_set1_ps(0.5f), a5 = _mm512_set1_ps(0.6f),
         a6 = _mm512_set1_ps(0.7f), a7 = _mm512_set1_ps(0.8f), a8 = _mm512_set1_ps(0.9f),
         a9 = _mm512_set1_ps(1.0f), a10 = _mm512_set1_ps(1.1f), a11 = _mm512_set1_ps(1.2f);
  for (int64_t it = 0; it < iterations; ++it) {
    a0 = _mm512_dpbf16_ps(a0, x, y);
    a1 = _mm512_dpbf16_ps(a1, x, y);
    a2 = _mm512_dpbf16_ps(a2, x, y);
    a3 = _mm512_dpbf16_ps(a3, x, y);
    a4 = _mm512_dpbf16_ps(a4, x, y);
    a5 = _mm512_dpbf16_ps(a5, x, y);
    a6 = _mm512_dpbf16_ps(a6, x, y);
    a7 = _mm512_dpbf16_ps(a7, x, y);
    a8 = _mm512_dpbf16_ps(a8, x, y);
    a9 = _mm512_dpbf16_ps(a9, x, y);
    a10 = _mm512_dpbf16_ps(a10, x, y);
    a11 = _mm512_dpbf16_ps(a11, x, y);
    __asm__ volatile("" : "+v"(a0), "+v"(a1), "+v"(a2), "+v"(a3), "+v"(a4), "+v"(a5));
    __asm__ volatile("" : "+v"(a6), "+v"(a7), "+v"(a8), "+v"(a9), "+v"(a10), "+v"(a11));
  }
  const __m512 s = _mm512_add_ps(
      _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(a0, a1), _mm512_add_ps(a2, a3)),
                    _mm512_add_ps(_mm512_add_ps(a4, a5), _mm512_add_ps(a6, a7))),
      _mm512_add_ps(_mm512_add_ps(a8, a9), _mm512_add_ps(a10, a11)));
  *sink += _mm512_reduce_add_ps(s);
  return iterations * 12 * 4 * W;
}

}  // namespace

extern const Bf16GemmKernels kBf16GemmKernels = {
    MR, NR, MC, KC, NC, pack_a, pack_b, macro_kernel, convert, dot_peak,
};

}  // namespace mf::isa_avx512bf16

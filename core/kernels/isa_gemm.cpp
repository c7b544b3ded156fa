// SGEMM building blocks for one ISA level, compiled three times (cmake/MultiIsa.cmake) into
// mf::isa_scalar / isa_avx2 / isa_avx512; each copy exports one SgemmIsaKernels table (gemm.h).
//
//   pack_a / pack_b   copy a block of op(A) / op(B) into zero-padded micro-panels
//   macro_kernel      sweeps one packed (mc x kc) A block against one packed (kc x nc) B block,
//                     MR x NR register tiles, alpha/beta and the bias/ReLU epilogue in the store
//   direct            the unpacked kernel for small problems (no packing copies at all)
//   fma_peak          a register-only FMA loop: the throughput ceiling the benchmark reports
//
// Not here: the blocking loops, threads and buffers (gemm_dispatch.cpp). Nothing here allocates
// or knows about threads. Every element of C is a plain sequential sum over k in one tile's
// accumulator, whatever tile it sits in (a short row panel runs the same code on fewer rows, a
// narrow column edge on a padded copy), so how rows or columns are split between threads never
// changes a bit.
//
// gemm.h is included for the table type only; its one template (gemm_reference) is not
// instantiated here, so no ISA-specific copy of it can be emitted (the MultiIsa.cmake rule).
#include <cstdint>
#include <cstring>

#include "core/kernels/gemm.h"
#include "core/kernels/simd.h"

// GCC 12's AVX-512 headers trip -Wuninitialized / -Wmaybe-uninitialized at every inlined
// _mm512_max_ps / extract (their `__Y = __Y` idiom; GCC bug 105593, fixed in 13).
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ < 13
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace mf::MF_ISA_NS {
namespace {

constexpr int W = kVecWidth;

// Register tile MR x NR (NR = NV vectors). AVX-512: 14 x 32 uses 28 of the 32 zmm registers
// for accumulators, 2 for the B row, broadcasts come from memory operands; per k it does 28 FMAs
// for 2 loads + 14 broadcasts. AVX2: the classic 6 x 16 (12 of 16 ymm). Scalar: 4 x 4.
// Cache blocks (floats): the packed A block MC x KC in L2 (224 x 512 x 4 B = 448 KB of the
// 1 MB), the packed B block KC x NC in L3. AVX-512's KC = 512 makes the B micro-panel
// (512 x 32 x 4 B = 64 KB) larger than Zen 5's 48 KB L1, yet it measured 6-10 % faster than
// KC 256 / MC 462 (one K block for K <= 512, half the C-tile passes): single-thread CPU-time
// GFLOP/s on this EPYC, docs/bench-gemm.md. Measured choices, not derived ones.
#if MF_ISA_LEVEL == 2
constexpr int MR = 14, NV = 2;
constexpr int64_t MC = 224, KC = 512, NC = 4096;
#elif MF_ISA_LEVEL == 1
constexpr int MR = 6, NV = 2;
constexpr int64_t MC = 144, KC = 256, NC = 4096;
#else
constexpr int MR = 4, NV = 4;
constexpr int64_t MC = 128, KC = 256, NC = 2048;
#endif
constexpr int NR = NV * W;
constexpr int64_t kChunk = 8;  // k rows per pass of the strided packing copies

// The store of one tile row: c[0:NR] = epi(alpha*acc + beta*c + bias) with beta == 0 never
// reading c, bias null for none, relu clamping at 0.
inline vf epilogue_lane(vf acc, const float* c, const vf& valpha, float beta, const vf& vbeta,
                        const float* bias, bool relu) {
  vf r = vmul(valpha, acc);
  if (beta == 1.0f) r = vadd(r, vload(c));
  else if (beta != 0.0f) r = vfmadd(vbeta, vload(c), r);
  if (bias) r = vadd(r, vload(bias));
  if (relu) r = vmax(r, vzero());
  return r;
}

// C[0:R, 0:NR] = epi(alpha * sum_k a[k, 0:R]^T b[k, 0:NR] + beta*C), R <= MR rows
//   a: [kc][MR] packed A micro-panel (R rows used), b: [kc][NR] packed B micro-panel, C row
//   stride ldc, bias: [NR] or null. R < MR serves the last row panel of a block directly
//   (no padded copy, no FMAs on padding rows); each row gets the same arithmetic either way.
template <int R>
inline void micro_kernel_rows(int64_t kc, const float* __restrict a, const float* __restrict b,
                              float* __restrict c, int64_t ldc, float alpha, float beta,
                              const float* bias, bool relu) {
  vf acc[R][NV];
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) acc[i][v] = vzero();
  // The C tile (read or written after the k loop): first and last line of every row.
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i) {
    __builtin_prefetch(c + i * ldc, 1, 3);
    __builtin_prefetch(c + i * ldc + NR - 1, 1, 3);
  }
#pragma GCC unroll 2
  for (int64_t k = 0; k < kc; ++k) {
    vf bv[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) bv[v] = vload(b + v * W);
#pragma GCC unroll 16
    for (int i = 0; i < R; ++i) {
      const vf ai = vset1(a[i]);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[i][v] = vfmadd(ai, bv[v], acc[i][v]);
    }
    a += MR;
    b += NR;
  }
  const vf valpha = vset1(alpha), vbeta = vset1(beta);
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      float* cv = c + i * ldc + v * W;
      vstore(cv, epilogue_lane(acc[i][v], cv, valpha, beta, vbeta, bias ? bias + v * W : nullptr, relu));
    }
}

inline void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b,
                         float* __restrict c, int64_t ldc, float alpha, float beta,
                         const float* bias, bool relu) {
  micro_kernel_rows<MR>(kc, a, b, c, ldc, alpha, beta, bias, relu);
}

// micro_kernel_rows<mr> for a run-time mr in [1, R].
template <int R>
void micro_kernel_first_rows(int mr, int64_t kc, const float* a, const float* b, float* c, int64_t ldc,
                             float alpha, float beta, const float* bias, bool relu) {
  if (mr == R) micro_kernel_rows<R>(kc, a, b, c, ldc, alpha, beta, bias, relu);
  else if constexpr (R > 1) micro_kernel_first_rows<R - 1>(mr, kc, a, b, c, ldc, alpha, beta, bias, relu);
}

// Edge tile with nr < NR columns: the same micro-kernel on a zero-padded MR x NR copy, so the
// valid elements get exactly the arithmetic they would get in a full tile.
void edge_tile(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t mr,
               int64_t nr, float alpha, float beta, const float* bias, bool relu) {
  alignas(64) float tile[MR * NR];    // [MR][NR]
  alignas(64) float tile_bias[NR];  // [NR]
  std::memset(tile, 0, sizeof(tile));
  if (beta != 0.0f)
    for (int64_t i = 0; i < mr; ++i) std::memcpy(tile + i * NR, c + i * ldc, sizeof(float) * nr);
  if (bias) {
    std::memset(tile_bias, 0, sizeof(tile_bias));
    std::memcpy(tile_bias, bias, sizeof(float) * nr);
  }
  micro_kernel(kc, a, b, tile, NR, alpha, beta, bias ? tile_bias : nullptr, relu);
  for (int64_t i = 0; i < mr; ++i) std::memcpy(c + i * ldc, tile + i * NR, sizeof(float) * nr);
}

// Packs op(A)[0:mc, 0:kc] into ceil(mc/MR) panels, panel p = [kc][MR] holding rows p*MR.., rows
// past mc zero. op(A)[i, k] = trans_a ? A[k*lda + i] : A[i*lda + k].
void pack_a(bool trans_a, const float* A, int64_t lda, int64_t mc, int64_t kc, float* pa) {
  for (int64_t p = 0; p < mc; p += MR) {
    const int64_t mr = kmin<int64_t>(MR, mc - p);
    float* dst = pa + (p / MR) * kc * MR;
    if (trans_a) {
      continue;  // below, k-chunk outer
    } else if (mr == MR) {
      // Transposing copy: MR row streams read along k, written MR-interleaved.
      const float* rows[MR];
      for (int r = 0; r < MR; ++r) rows[r] = A + (p + r) * lda;
      for (int64_t k = 0; k < kc; ++k) {
#pragma GCC unroll 16
        for (int r = 0; r < MR; ++r) dst[k * MR + r] = rows[r][k];
      }
    } else {
      for (int64_t k = 0; k < kc; ++k) {
        int64_t r = 0;
        for (; r < mr; ++r) dst[k * MR + r] = A[(p + r) * lda + k];
        for (; r < MR; ++r) dst[k * MR + r] = 0.0f;
      }
    }
  }
  if (!trans_a) return;
  // op(A) rows are columns of the stored [K, M] matrix: copy MR-float runs; chunks of kChunk k
  // rows outer so the reads walk a few stored rows sequentially instead of striding down them.
  for (int64_t k0 = 0; k0 < kc; k0 += kChunk) {
    const int64_t k1 = kmin<int64_t>(kc, k0 + kChunk);
    for (int64_t p = 0; p < mc; p += MR) {
      const int64_t mr = kmin<int64_t>(MR, mc - p);
      float* dst = pa + (p / MR) * kc * MR;
      for (int64_t k = k0; k < k1; ++k) {
        float* d = dst + k * MR;
        const float* src = A + k * lda + p;
        int64_t r = 0;
        for (; r < mr; ++r) d[r] = src[r];
        for (; r < MR; ++r) d[r] = 0.0f;
      }
    }
  }
}

// Packs op(B)[0:kc, 0:nc] into ceil(nc/NR) panels, panel q = [kc][NR] holding columns q*NR..,
// columns past nc zero. op(B)[k, j] = trans_b ? B[j*ldb + k] : B[k*ldb + j].
void pack_b(bool trans_b, const float* B, int64_t ldb, int64_t kc, int64_t nc, float* pb) {
  for (int64_t q = 0; q < nc; q += NR) {
    const int64_t nr = kmin<int64_t>(NR, nc - q);
    float* dst = pb + (q / NR) * kc * NR;
    if (!trans_b && nr == NR) {
      continue;  // below, k-chunk outer
    } else if (!trans_b) {
      for (int64_t k = 0; k < kc; ++k) {
        int64_t j = 0;
        for (; j < nr; ++j) dst[k * NR + j] = B[k * ldb + q + j];
        for (; j < NR; ++j) dst[k * NR + j] = 0.0f;
      }
    } else if (nr == NR) {
      const float* cols[NR];
      for (int j = 0; j < NR; ++j) cols[j] = B + (q + j) * ldb;
      for (int64_t k = 0; k < kc; ++k) {
#pragma GCC unroll 32
        for (int j = 0; j < NR; ++j) dst[k * NR + j] = cols[j][k];
      }
    } else {
      for (int64_t k = 0; k < kc; ++k) {
        int64_t j = 0;
        for (; j < nr; ++j) dst[k * NR + j] = B[(q + j) * ldb + k];
        for (; j < NR; ++j) dst[k * NR + j] = 0.0f;
      }
    }
  }
  if (trans_b) return;
  // Full panels of a row-major B: chunks of kChunk rows outer, so the reads walk kChunk rows of
  // B sequentially (not down one NR-wide column strip with a stride of ldb).
  const int64_t full_panels = nc / NR;
  for (int64_t k0 = 0; k0 < kc; k0 += kChunk) {
    const int64_t k1 = kmin<int64_t>(kc, k0 + kChunk);
    for (int64_t q = 0; q < full_panels; ++q) {
      float* dst = pb + q * kc * NR;
      const float* src = B + q * NR;
      for (int64_t k = k0; k < k1; ++k) {
#pragma GCC unroll 4
        for (int v = 0; v < NV; ++v) vstore(dst + k * NR + v * W, vload(src + k * ldb + v * W));
      }
    }
  }
}

// C[0:mc, 0:nc] = epi(alpha * Apacked Bpacked + beta*C): pa from pack_a (mc x kc), pb from
// pack_b (kc x nc), bias [nc] or null. Column panels outer so one B micro-panel stays in L1
// while the whole A block streams past it from L2.
void macro_kernel(int64_t mc, int64_t nc, int64_t kc, const float* pa, const float* pb, float* C,
                  int64_t ldc, float alpha, float beta, const float* bias, int relu) {
  for (int64_t jr = 0; jr < nc; jr += NR) {
    const int64_t nr = kmin<int64_t>(NR, nc - jr);
    const float* b = pb + (jr / NR) * kc * NR;
    const float* bias_j = bias ? bias + jr : nullptr;
    for (int64_t ir = 0; ir < mc; ir += MR) {
      const int64_t mr = kmin<int64_t>(MR, mc - ir);
      const float* a = pa + (ir / MR) * kc * MR;
      float* c = C + ir * ldc + jr;
      if (mr == MR && nr == NR) micro_kernel(kc, a, b, c, ldc, alpha, beta, bias_j, relu != 0);
      else if (nr == NR) micro_kernel_first_rows<MR>(static_cast<int>(mr), kc, a, b, c, ldc, alpha, beta, bias_j, relu != 0);
      else edge_tile(kc, a, b, c, ldc, mr, nr, alpha, beta, bias_j, relu != 0);
    }
  }
}

// Direct (unpacked) tile of R rows x DV vectors at C[0:R, 0:DV*W]:
//   a(i, k) = A[i*a_rs + k*a_cs],  b(k, j) = B[k*ldb + j] (row-major, contiguous in j).
// DR rows: 8 x 2 accumulators of 32 zmm registers (AVX-512), 4 x 2 of 16 ymm (AVX2).
constexpr int DR = W == 16 ? 8 : 4, DV = 2;
template <int R>
inline void direct_tile(int64_t K, const float* A, int64_t a_rs, int64_t a_cs, const float* B,
                        int64_t ldb, float* C, int64_t ldc, float alpha, float beta,
                        const float* bias, bool relu) {
  vf acc[R][DV];
#pragma GCC unroll 8
  for (int i = 0; i < R; ++i)
#pragma GCC unroll 2
    for (int v = 0; v < DV; ++v) acc[i][v] = vzero();
  for (int64_t k = 0; k < K; ++k) {
    vf bv[DV];
#pragma GCC unroll 2
    for (int v = 0; v < DV; ++v) bv[v] = vload(B + k * ldb + v * W);
#pragma GCC unroll 8
    for (int i = 0; i < R; ++i) {
      const vf ai = vset1(A[i * a_rs + k * a_cs]);
#pragma GCC unroll 2
      for (int v = 0; v < DV; ++v) acc[i][v] = vfmadd(ai, bv[v], acc[i][v]);
    }
  }
  const vf valpha = vset1(alpha), vbeta = vset1(beta);
#pragma GCC unroll 8
  for (int i = 0; i < R; ++i)
#pragma GCC unroll 2
    for (int v = 0; v < DV; ++v) {
      float* cv = C + i * ldc + v * W;
      vstore(cv, epilogue_lane(acc[i][v], cv, valpha, beta, vbeta, bias ? bias + v * W : nullptr, relu));
    }
}

// One element by the same sequential k sum (the columns past the last full DV*W block).
inline void direct_element(int64_t K, const float* A, int64_t a_cs, const float* B, int64_t ldb,
                           float* c, float alpha, float beta, const float* bias, bool relu) {
  float acc = 0.0f;
  for (int64_t k = 0; k < K; ++k) acc += A[k * a_cs] * B[k * ldb];
  float r = alpha * acc;
  if (beta != 0.0f) r += beta * *c;
  if (bias) r += *bias;
  if (relu) r = r > 0.0f ? r : 0.0f;  // as vmax(r, 0): NaN gives 0
  *c = r;
}

#if MF_ISA_LEVEL == 2
// Direct tile of R rows x the last n < 2W columns, one masked vector of up to W lanes at a time
// (products narrower than a tile, e.g. attention's L x L scores at L = 8). Lane j is the same
// sequential k sum, one FMA per k, and the same epilogue that direct_element computes for
// column j (compiled with FMA contraction), so the result does not change with the path.
template <int R>
inline void direct_tile_masked(int64_t n, int64_t K, const float* A, int64_t a_rs, int64_t a_cs, const float* B,
                               int64_t ldb, float* C, int64_t ldc, float alpha, float beta, const float* bias,
                               bool relu) {
  const __mmask16 m = static_cast<__mmask16>((1u << n) - 1u);
  vf acc[R];
#pragma GCC unroll 8
  for (int i = 0; i < R; ++i) acc[i] = vzero();
  for (int64_t k = 0; k < K; ++k) {
    const vf bv = _mm512_maskz_loadu_ps(m, B + k * ldb);
#pragma GCC unroll 8
    for (int i = 0; i < R; ++i) acc[i] = vfmadd(vset1(A[i * a_rs + k * a_cs]), bv, acc[i]);
  }
  const vf valpha = vset1(alpha), vbeta = vset1(beta);
#pragma GCC unroll 8
  for (int i = 0; i < R; ++i) {
    float* c = C + i * ldc;
    vf r = vmul(valpha, acc[i]);
    if (beta == 1.0f) r = vadd(r, _mm512_maskz_loadu_ps(m, c));
    else if (beta != 0.0f) r = vfmadd(vbeta, _mm512_maskz_loadu_ps(m, c), r);
    if (bias) r = vadd(r, _mm512_maskz_loadu_ps(m, bias));
    if (relu) r = vmax(r, vzero());
    _mm512_mask_storeu_ps(c, m, r);
  }
}
#endif

// C = epi(alpha op(A) op(B) + beta C) without packing. op(B) must be row-major here (the
// dispatcher transposes a trans_b operand into scratch first). Column panels outer, row tiles
// inner: each K x DV*W panel of B is read from memory once and then reused from cache by every
// row tile (the inference engine's products have few rows and weights larger than L2, which the
// rows-outer order streamed once per DR rows). Each element is the same sequential k sum in either
// order, so the results do not depend on it.
void direct(bool trans_a, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
            int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc,
            const float* bias, int relu) {
  const int64_t a_rs = trans_a ? 1 : lda, a_cs = trans_a ? lda : 1;
  int64_t j = 0;
  for (; j + DV * W <= N; j += DV * W) {
    const float* bias_j = bias ? bias + j : nullptr;
    int64_t i = 0;
    for (; i + DR <= M; i += DR)
      direct_tile<DR>(K, A + i * a_rs, a_rs, a_cs, B + j, ldb, C + i * ldc + j, ldc, alpha, beta, bias_j, relu != 0);
    for (; i < M; ++i)
      direct_tile<1>(K, A + i * a_rs, a_rs, a_cs, B + j, ldb, C + i * ldc + j, ldc, alpha, beta, bias_j, relu != 0);
  }
#if MF_ISA_LEVEL == 2
  for (; j < N; j += W) {  // the last columns, W at a time, masked
    const int64_t n = kmin<int64_t>(W, N - j);
    const float* bias_j = bias ? bias + j : nullptr;
    int64_t i = 0;
    for (; i + DR <= M; i += DR)
      direct_tile_masked<DR>(n, K, A + i * a_rs, a_rs, a_cs, B + j, ldb, C + i * ldc + j, ldc, alpha, beta, bias_j,
                             relu != 0);
    for (; i < M; ++i)
      direct_tile_masked<1>(n, K, A + i * a_rs, a_rs, a_cs, B + j, ldb, C + i * ldc + j, ldc, alpha, beta, bias_j,
                            relu != 0);
  }
#endif
  for (; j < N; ++j)
    for (int64_t i = 0; i < M; ++i)
      direct_element(K, A + i * a_rs, a_cs, B + j, ldb, C + i * ldc + j, alpha, beta, bias ? bias + j : nullptr,
                     relu != 0);
}

// iterations x 12 independent vector FMA chains (a = a*x + y, which stays bounded and normal);
// returns the flops done, 2 per lane per FMA. Twelve chains cover latency 4 x 2 FMA pipes with
// room to spare; the asm barrier keeps the compiler from folding the loop.
int64_t fma_peak(int64_t iterations, float* sink) {
  const vf x = vset1(0.999999f), y = vset1(1e-3f);
  vf a0 = vset1(0.1f), a1 = vset1(0.2f), a2 = vset1(0.3f), a3 = vset1(0.4f), a4 = vset1(0.5f),
     a5 = vset1(0.6f), a6 = vset1(0.7f), a7 = vset1(0.8f), a8 = vset1(0.9f), a9 = vset1(1.0f),
     a10 = vset1(1.1f), a11 = vset1(1.2f);
  for (int64_t it = 0; it < iterations; ++it) {
    a0 = vfmadd(a0, x, y);
    a1 = vfmadd(a1, x, y);
    a2 = vfmadd(a2, x, y);
    a3 = vfmadd(a3, x, y);
    a4 = vfmadd(a4, x, y);
    a5 = vfmadd(a5, x, y);
    a6 = vfmadd(a6, x, y);
    a7 = vfmadd(a7, x, y);
    a8 = vfmadd(a8, x, y);
    a9 = vfmadd(a9, x, y);
    a10 = vfmadd(a10, x, y);
    a11 = vfmadd(a11, x, y);
    __asm__ volatile("" : "+x"(a0), "+x"(a1), "+x"(a2), "+x"(a3), "+x"(a4), "+x"(a5));
    __asm__ volatile("" : "+x"(a6), "+x"(a7), "+x"(a8), "+x"(a9), "+x"(a10), "+x"(a11));
  }
  const vf s = vadd(vadd(vadd(a0, a1), vadd(a2, a3)), vadd(vadd(vadd(a4, a5), vadd(a6, a7)),
                                                            vadd(vadd(a8, a9), vadd(a10, a11))));
  *sink += vreduce_add(s);
  return iterations * 12 * 2 * W;
}

}  // namespace

extern const SgemmIsaKernels kSgemmKernels = {
    MR, NR, MC, KC, NC, pack_a, pack_b, macro_kernel, direct, fma_peak,
};

}  // namespace mf::MF_ISA_NS

// The GEMM driver (gemm.h): argument checks, the BLIS/GotoBLAS blocking loops, the split of
// output blocks between OpenMP threads and the per-thread packing buffers. The arithmetic is in
// the per-ISA kernel tables of core/kernels/isa_gemm.cpp.
//
// Loop nest of the packed path (floats; mr x nr register tile, mc / kc / nc cache blocks):
//   for jc in N step nc:                      B block kc x nc
//     for pc in K step kc:                    kc: K split into equal blocks <= KC (fixed per ISA)
//       pack op(B)[pc:+kc, jc:+nc]            the panels this thread uses, into its own buffer
//       for ic in this thread's rows step mc: A block mc x kc, packed per thread (L2)
//         pack op(A)[ic:+mc, pc:+kc]
//         macro_kernel over this thread's columns of the block
// Threads own disjoint rows of C (or, for short wide products, disjoint column panels), so no C
// element is written by two threads, and the K order of every element (pc ascending, k ascending
// inside a block) does not depend on the thread count: results are bit-identical for any count.
// Each thread packs the B panels it multiplies into its own buffer (with a row split both pack
// the whole block: a vector copy, cheap next to the flops), so the team never synchronises
// inside a product: on a loaded machine a descheduled thread does not stall the other at a
// barrier once per K block.
//
// Buffers are thread_local, 64-byte aligned and only grow, so steady-state calls do not allocate.
// The double gemm is a plain row-parallel loop (gradient checks only).
//
// Precision::Bf16 (bf16_gemm_available() only) runs the same loop nest over the bf16 kernel
// table (core/kernels/bf16_gemm.cpp): the packing converts to bf16, panels hold k pairs. It has no
// direct path: every size is packed (the conversion is the packing), on one thread below the same
// parallel threshold.
#include "core/kernels/gemm.h"

#include <omp.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <new>
#include <stdexcept>
#include <string>

#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/precision.h"
#include "core/profile.h"

namespace mf {

const SgemmIsaKernels& sgemm_isa_kernels() {
  return per_isa(active_isa(), isa_scalar::kSgemmKernels, isa_avx2::kSgemmKernels, isa_avx512::kSgemmKernels);
}

namespace {

// Products with at most this many multiply-adds (M*N*K) run the direct kernel: no packing, one
// thread. Measured on AMD EPYC (Zen 5) when the kernels were first written: packing stops paying
// below about 40^3 (not re-measured with the current blocking, docs/bench-gemm.md).
constexpr int64_t kDirectMaxWork = int64_t{48} * 48 * 48;
// Products with fewer multiply-adds stay on one thread (starting the team costs more than the
// second core gains). Measured with the first implementation, as above.
constexpr int64_t kParallelMinWork = int64_t{96} * 96 * 96;

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }
int64_t round_up(int64_t a, int64_t b) { return ceil_div(a, b) * b; }

// What the loop nest needs to know of a kernel table: the packed element type and the length of
// a k panel row count (fp32: kc floats; bf16: kc rounded up to whole k pairs).
template <class Kern>
struct PackedTraits;
template <>
struct PackedTraits<SgemmIsaKernels> {
  using Elem = float;
  static int64_t panel_k(int64_t kc) { return kc; }
};
template <>
struct PackedTraits<Bf16GemmKernels> {
  using Elem = uint16_t;
  static int64_t panel_k(int64_t kc) { return round_up(kc, 2); }
};


// A growable 64-byte-aligned float buffer; grows to the largest request seen, never shrinks.
struct ScratchBuffer {
  float* data = nullptr;
  size_t capacity = 0;  // floats
  float* reserve(size_t floats) {
    if (floats > capacity) {
      std::free(data);
      const size_t bytes = static_cast<size_t>(round_up(static_cast<int64_t>(floats * sizeof(float)), 64));
      data = static_cast<float*>(std::aligned_alloc(64, bytes));
      if (data == nullptr) {
        capacity = 0;
        throw std::bad_alloc();
      }
      capacity = floats;
    }
    return data;
  }
  ~ScratchBuffer() { std::free(data); }
};
thread_local ScratchBuffer t_packed_a;  // [mc/mr][kc][mr], this thread's A block (bf16: [kc/2][mr][2])
thread_local ScratchBuffer t_packed_b;  // [nc/nr][kc][nr], this thread's B block (bf16: [kc/2][nr][2])

// The buffer as `elems` packed elements (float, or bf16 bits two per float slot).
template <class E>
E* reserve_elems(ScratchBuffer& buf, int64_t elems) {
  const size_t floats = static_cast<size_t>((elems * static_cast<int64_t>(sizeof(E)) + 3) / 4);
  return reinterpret_cast<E*>(buf.reserve(floats));
}
thread_local ScratchBuffer t_direct_b;  // [K][N], op(B) made row-major for the direct kernel

[[noreturn]] void throw_arg(const char* fn, const std::string& what) {
  throw std::invalid_argument(std::string(fn) + " (core/kernels/gemm_dispatch.cpp): " + what);
}

template <class T>
void check_gemm_args(const char* fn, bool ta, bool tb, int64_t M, int64_t N, int64_t K, const T* A,
                     int64_t lda, const T* B, int64_t ldb, const T* C, int64_t ldc) {
  if (M < 0 || N < 0 || K < 0)
    throw_arg(fn, "sizes must be >= 0 (got M = " + std::to_string(M) + ", N = " + std::to_string(N) +
                      ", K = " + std::to_string(K) + ")");
  const int64_t lda_min = std::max<int64_t>(1, ta ? M : K);
  const int64_t ldb_min = std::max<int64_t>(1, tb ? K : N);
  const int64_t ldc_min = std::max<int64_t>(1, N);
  if (lda < lda_min)
    throw_arg(fn, std::string("lda must be >= ") + (ta ? "M" : "K") + " = " + std::to_string(lda_min) +
                      " for A stored " + (ta ? "[K, M]" : "[M, K]") + " (got lda = " + std::to_string(lda) + ")");
  if (ldb < ldb_min)
    throw_arg(fn, std::string("ldb must be >= ") + (tb ? "K" : "N") + " = " + std::to_string(ldb_min) +
                      " for B stored " + (tb ? "[N, K]" : "[K, N]") + " (got ldb = " + std::to_string(ldb) + ")");
  if (ldc < ldc_min)
    throw_arg(fn, "ldc must be >= N = " + std::to_string(ldc_min) + " (got ldc = " + std::to_string(ldc) + ")");
  if (M > 0 && N > 0) {
    if (C == nullptr) throw_arg(fn, "C is null for a non-empty [M, N] output");
    if (K > 0 && (A == nullptr || B == nullptr)) throw_arg(fn, "A or B is null with K > 0");
  }
}

// C = epi(beta*C): the product term is empty (K == 0 or alpha == 0); beta == 0 does not read C.
void scale_c_epilogue(int64_t M, int64_t N, float beta, float* C, int64_t ldc, const float* bias, bool relu) {
  for (int64_t i = 0; i < M; ++i) {
    float* c = C + i * ldc;
    for (int64_t j = 0; j < N; ++j) {
      float r = beta == 0.0f ? 0.0f : beta * c[j];
      if (bias) r += bias[j];
      if (relu) r = r > 0.0f ? r : 0.0f;
      c[j] = r;
    }
  }
}

// The direct path: one thread, no packing (op(B) transposed into scratch first if needed).
void sgemm_direct(const SgemmIsaKernels& kern, bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha,
                  const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc,
                  const float* bias, bool relu) {
  if (tb) {
    float* bt = t_direct_b.reserve(static_cast<size_t>(K * N));  // [K][N]
    for (int64_t j = 0; j < N; ++j)
      for (int64_t k = 0; k < K; ++k) bt[k * N + j] = B[j * ldb + k];
    B = bt;
    ldb = N;
  }
  kern.direct(ta, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, bias, relu ? 1 : 0);
}

// The packed path (loop nest in the file comment) on nt threads; Kern is SgemmIsaKernels or
// Bf16GemmKernels.
template <class Kern>
void sgemm_packed(const Kern& kern, bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha,
                  const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc,
                  const float* bias, bool relu, int nt) {
  const int64_t MR = kern.mr, NR = kern.nr;
  // K blocks of equal size <= KC: depends on K and the ISA only (this fixes the summation order).
  const int64_t k_blocks = ceil_div(K, kern.kc);
  const int64_t kc_max = ceil_div(K, k_blocks);
  const int64_t nc_max = std::min(round_up(N, NR), round_up(kern.nc, NR));
  using Elem = typename PackedTraits<Kern>::Elem;
  const int64_t b_block_elems = PackedTraits<Kern>::panel_k(kc_max) * nc_max;
  // Rows to threads when there are enough row panels to balance, else column panels.
  const int64_t m_panels = ceil_div(M, MR);
  const bool split_rows = nt == 1 || m_panels >= 4 * nt || m_panels >= ceil_div(std::min(N, nc_max), NR);

  // The team's work, thread t of nth. No barriers: threads share nothing but A, B and their
  // disjoint parts of C. nt == 1 runs on the caller without entering an OpenMP region
  // (core/parallel.h: libgomp allocates a team for every one-thread region).
  auto run = [&](const int64_t t, const int64_t nth) {
    // This thread's rows [m0, m1).
    int64_t m0 = 0, m1 = M;
    if (split_rows) {
      m0 = std::min(M, (m_panels * t / nth) * MR);
      m1 = std::min(M, (m_panels * (t + 1) / nth) * MR);
    }
    const int64_t m_blocks = std::max<int64_t>(1, ceil_div(m1 - m0, kern.mc));
    const int64_t mc_max = round_up(std::max<int64_t>(1, ceil_div(m1 - m0, m_blocks)), MR);
    Elem* packed_a = reserve_elems<Elem>(t_packed_a, mc_max * PackedTraits<Kern>::panel_k(kc_max));
    Elem* pb = reserve_elems<Elem>(t_packed_b, b_block_elems);
    for (int64_t jc = 0; jc < N; jc += nc_max) {
      const int64_t nc = std::min(nc_max, N - jc);
      const int64_t n_panels = ceil_div(nc, NR);
      // This thread's column panels [q0, q1) of the block.
      int64_t q0 = 0, q1 = n_panels;
      if (!split_rows) {
        q0 = n_panels * t / nth;
        q1 = n_panels * (t + 1) / nth;
      }
      for (int64_t kb = 0; kb < k_blocks; ++kb) {
        const int64_t pc = kb * kc_max;
        const int64_t kc = std::min(kc_max, K - pc);
        const int64_t kp = PackedTraits<Kern>::panel_k(kc);  // k length of a packed panel
        // Pack the B panels this thread multiplies: the whole block (row split) or its own
        // panels (column split), into its own buffer.
        if (q1 > q0) {
          const int64_t j = jc + q0 * NR;
          const float* b_origin = tb ? B + j * ldb + pc : B + pc * ldb + j;
          kern.pack_b(tb, b_origin, ldb, kc, std::min(nc, q1 * NR) - q0 * NR, pb + q0 * kp * NR);
        }
        const float beta_k = kb == 0 ? beta : 1.0f;
        const bool last_k = kb + 1 == k_blocks;
        const int64_t col0 = q0 * NR, cols = std::min(nc, q1 * NR) - col0;
        if (cols <= 0) continue;
        const float* bias_k = last_k && bias ? bias + jc + col0 : nullptr;
        for (int64_t ic = m0; ic < m1; ic += mc_max) {
          const int64_t mc = std::min(mc_max, m1 - ic);
          const float* a_origin = ta ? A + pc * lda + ic : A + ic * lda + pc;
          kern.pack_a(ta, a_origin, lda, mc, kc, packed_a);
          kern.macro_kernel(mc, cols, kc, packed_a, pb + q0 * kp * NR, C + ic * ldc + jc + col0, ldc, alpha, beta_k,
                            bias_k, last_k && relu ? 1 : 0);
        }
      }
    }
  };
  if (nt > 1) {
#pragma omp parallel num_threads(nt)
    run(omp_get_thread_num(), omp_get_num_threads());
  } else {
    run(0, 1);
  }
}

void sgemm(const char* fn, bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
           int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc, const float* bias,
           bool relu, Precision precision = Precision::Fp32) {
  check_gemm_args(fn, ta, tb, M, N, K, A, lda, B, ldb, C, ldc);
  if (M == 0 || N == 0) return;
  if (K == 0 || alpha == 0.0f) {
    scale_c_epilogue(M, N, beta, C, ldc, bias, relu);
    return;
  }
  const int64_t work = M * N * K;
  if (prof::enabled()) prof::add_gemm_flops(2 * work);
  if (precision == Precision::Bf16) {
    if (const Bf16GemmKernels* bk = bf16_gemm_kernels()) {
      const int nt = (work < kParallelMinWork || omp_in_parallel()) ? 1 : num_threads();
      sgemm_packed(*bk, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, bias, relu, nt);
      return;
    }
  }
  const SgemmIsaKernels& kern = sgemm_isa_kernels();
  if (work <= kDirectMaxWork) {
    sgemm_direct(kern, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, bias, relu);
    return;
  }
  const int nt = (work < kParallelMinWork || omp_in_parallel()) ? 1 : num_threads();
  sgemm_packed(kern, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, bias, relu, nt);
}

// C = alpha op(A) op(B) + beta C, rows split over threads (each row by one thread, k ascending).
template <class T>
void gemm_simple(bool ta, bool tb, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda,
                 const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
  const bool skip_product = K == 0 || alpha == T(0);
  parallel_for(M, worth_parallel(M * N * K), [&](int64_t i) {
    T* c = C + i * ldc;
    if (beta == T(0)) std::fill_n(c, N, T(0));
    else if (beta != T(1)) for (int64_t j = 0; j < N; ++j) c[j] *= beta;
    if (skip_product) return;
    for (int64_t k = 0; k < K; ++k) {
      const T a = alpha * (ta ? A[k * lda + i] : A[i * lda + k]);
      if (!tb) {
        const T* b = B + k * ldb;
        for (int64_t j = 0; j < N; ++j) c[j] += a * b[j];
      } else {
        for (int64_t j = 0; j < N; ++j) c[j] += a * B[j * ldb + k];
      }
    }
  });
}

}  // namespace

void gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A, int64_t lda,
          const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  sgemm("gemm", ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, nullptr, false);
}

void gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, double alpha, const double* A, int64_t lda,
          const double* B, int64_t ldb, double beta, double* C, int64_t ldc) {
  check_gemm_args("gemm", ta, tb, M, N, K, A, lda, B, ldb, C, ldc);
  gemm_simple(ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

void gemm_ex(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A, int64_t lda,
             const float* B, int64_t ldb, float beta, float* C, int64_t ldc, Epilogue ep, const float* bias) {
  if (ep != Epilogue::None && ep != Epilogue::Bias && ep != Epilogue::BiasRelu)
    throw_arg("gemm_ex", "unknown epilogue " + std::to_string(static_cast<int>(ep)));
  if (ep != Epilogue::None && bias == nullptr && N > 0)
    throw_arg("gemm_ex", "epilogue Bias/BiasRelu needs a bias [N] (got null)");
  sgemm("gemm_ex", ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, ep == Epilogue::None ? nullptr : bias,
        ep == Epilogue::BiasRelu);
}

void gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A, int64_t lda,
          const float* B, int64_t ldb, float beta, float* C, int64_t ldc, Precision precision) {
  sgemm("gemm", ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, nullptr, false, precision);
}

void gemm_ex(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A, int64_t lda,
             const float* B, int64_t ldb, float beta, float* C, int64_t ldc, Epilogue ep, const float* bias,
             Precision precision) {
  if (ep != Epilogue::None && ep != Epilogue::Bias && ep != Epilogue::BiasRelu)
    throw_arg("gemm_ex", "unknown epilogue " + std::to_string(static_cast<int>(ep)));
  if (ep != Epilogue::None && bias == nullptr && N > 0)
    throw_arg("gemm_ex", "epilogue Bias/BiasRelu needs a bias [N] (got null)");
  sgemm("gemm_ex", ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, ep == Epilogue::None ? nullptr : bias,
        ep == Epilogue::BiasRelu, precision);
}

void layer_gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A, int64_t lda,
                const float* B, int64_t ldb, float beta, float* C, int64_t ldc, Epilogue ep, const float* bias) {
  const Precision p = layer_precision();
  if (p == Precision::Fp32 && ep == Epilogue::None) {
    gemm(ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);  // exactly the fp32 call as before
    return;
  }
  gemm_ex(ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, ep, bias, p);
}

void layer_gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, double alpha, const double* A, int64_t lda,
                const double* B, int64_t ldb, double beta, double* C, int64_t ldc) {
  gemm(ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

const char* precision_name(Precision p) { return p == Precision::Bf16 ? "bf16" : "fp32"; }

Precision parse_precision(const char* name) {
  const std::string n = name ? name : "";
  if (n == "fp32") return Precision::Fp32;
  if (n == "bf16") return Precision::Bf16;
  throw std::invalid_argument("unknown precision '" + n + "' (expected fp32 or bf16)");
}

const Bf16GemmKernels* bf16_gemm_kernels() {
#if MF_HAVE_BF16_GEMM
  if (active_isa() == Isa::Avx512 && cpu_has_avx512_bf16()) return &isa_avx512bf16::kBf16GemmKernels;
#endif
  return nullptr;
}

bool bf16_gemm_available() { return bf16_gemm_kernels() != nullptr; }

uint16_t bf16_from_float(float x) {
  uint32_t u;
  std::memcpy(&u, &x, sizeof(u));
  const uint32_t exponent = u & 0x7F800000u, mantissa = u & 0x007FFFFFu;
  if (exponent == 0x7F800000u && mantissa != 0) return static_cast<uint16_t>((u >> 16) | 0x0040u);  // quiet NaN
  if (exponent == 0) return static_cast<uint16_t>((u >> 16) & 0x8000u);  // zero or denormal: signed zero
  u += 0x7FFFu + ((u >> 16) & 1u);  // round to nearest even (an overflow carries into Inf)
  return static_cast<uint16_t>(u >> 16);
}

float float_from_bf16(uint16_t b) {
  const uint32_t u = static_cast<uint32_t>(b) << 16;
  float x;
  std::memcpy(&x, &u, sizeof(x));
  return x;
}

bool bf16_convert_vector(const float* x, int64_t n, uint16_t* y) {
  const Bf16GemmKernels* k = bf16_gemm_kernels();
  if (!k) return false;
  k->convert(x, n, y);
  return true;
}

int64_t bf16_dot_peak_probe(int64_t iterations, float* sink) {
  const Bf16GemmKernels* k = bf16_gemm_kernels();
  return k ? k->dot_peak(iterations, sink) : 0;
}

void gemm_bf16_reference(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                         int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  auto round = [](float v) { return float_from_bf16(bf16_from_float(v)); };
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      float acc = 0.0f;
      for (int64_t k = 0; k < K; ++k) {
        const float a = round(ta ? A[k * lda + i] : A[i * lda + k]);
        const float b = round(tb ? B[j * ldb + k] : B[k * ldb + j]);
        acc += a * b;  // exact product (8 x 8 significant bits), one rounding in the add
      }
      C[i * ldc + j] = (beta == 0.0f ? 0.0f : beta * C[i * ldc + j]) + alpha * acc;
    }
}

GemmBlocking gemm_blocking() {
  const SgemmIsaKernels& k = sgemm_isa_kernels();
  return GemmBlocking{k.mr, k.nr, k.mc, k.kc, k.nc};
}

int64_t fma_peak_probe(int64_t iterations, float* sink) { return sgemm_isa_kernels().fma_peak(iterations, sink); }

}  // namespace mf

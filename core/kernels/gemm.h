// General matrix multiply, row-major:
//   C[M, N] = alpha * op(A) * op(B) + beta * C,   op(X) = X or X^T
// A is [M, K] (lda >= K) or, transposed, stored as [K, M] (lda >= M); likewise B is [K, N] or
// stored [N, K]. beta == 0 overwrites C without reading it (NaNs in C do not propagate).
// alpha == 0 or K == 0 (BLAS convention) skips the product: C = beta*C, A and B are not read.
// The float version dispatches on active_isa() to packed, cache-blocked micro-kernels
// (core/kernels/isa_gemm.cpp: AVX-512 14x32, AVX2 6x16, scalar 4x4 register tiles; the blocking
// loops, threads and buffers are in core/kernels/gemm_dispatch.cpp) and runs on the OpenMP pool;
// results are bit-identical for any thread count (each C element's K-sum is done in one fixed
// order: K blocks of a size fixed per ISA, sequential k inside a block). Small products skip the
// packing and stay on one thread. Called from inside a parallel region it runs on the calling
// thread only. Results differ between ISA levels in the last bits (FMA contraction, K blocks).
// Bad sizes or leading dimensions throw std::invalid_argument naming the function.
// The double version is a plain blocked loop used by gradient checks.
#pragma once
#include <cstdint>

namespace mf {

enum class Epilogue : int {
  None = 0,  // C = alpha*AB + beta*C
  Bias,      // ... + bias[n]
  BiasRelu,  // relu(... + bias[n])
};

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, double alpha, const double* A,
          int64_t lda, const double* B, int64_t ldb, double beta, double* C, int64_t ldc);

// Fused form: C = epilogue(alpha*op(A)*op(B) + beta*C + bias); bias is [N] (may be null for None).
void gemm_ex(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
             int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc,
             Epilogue epilogue, const float* bias);

// Tile and cache blocking of the float kernels for active_isa() (for benchmark reports):
// register tile mr x nr, packed A block mc x kc (L2), packed B block kc x nc (L3).
struct GemmBlocking {
  int64_t mr, nr, mc, kc, nc;
};
GemmBlocking gemm_blocking();

// FMA-throughput probe with the active ISA: `iterations` rounds of 12 independent vector FMA
// chains held in registers. Returns the flops done (2 per lane per FMA); adds a value to *sink so
// the loop is not optimised away. One thread; run it on every thread of a parallel region to
// measure the multi-thread peak.
int64_t fma_peak_probe(int64_t iterations, float* sink);

// ---- The per-ISA kernel table (core/kernels/isa_gemm.cpp, one copy per ISA level) ----
// Packed layouts: A block -> ceil(mc/mr) panels [kc][mr]; B block -> ceil(nc/nr) panels [kc][nr];
// both zero-padded past mc / nc. Pointers point at op(X)'s block origin in the caller's matrix.
struct SgemmIsaKernels {
  int64_t mr, nr;      // register tile
  int64_t mc, kc, nc;  // cache blocks (floats); kc also fixes the K-summation order
  // pa = pack(op(A)[0:mc, 0:kc]), op(A)[i, k] = trans_a ? A[k*lda + i] : A[i*lda + k]
  void (*pack_a)(bool trans_a, const float* A, int64_t lda, int64_t mc, int64_t kc, float* pa);
  // pb = pack(op(B)[0:kc, 0:nc]), op(B)[k, j] = trans_b ? B[j*ldb + k] : B[k*ldb + j]
  void (*pack_b)(bool trans_b, const float* B, int64_t ldb, int64_t kc, int64_t nc, float* pb);
  // C[0:mc, 0:nc] = epi(alpha * pa pb + beta C), epi = (+ bias[0:nc] if bias) then (relu if relu)
  void (*macro_kernel)(int64_t mc, int64_t nc, int64_t kc, const float* pa, const float* pb,
                       float* C, int64_t ldc, float alpha, float beta, const float* bias, int relu);
  // Same contract as gemm_ex without packing, one thread; B row-major [K, N] (ldb >= N).
  void (*direct)(bool trans_a, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                 int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc,
                 const float* bias, int relu);
  int64_t (*fma_peak)(int64_t iterations, float* sink);
};
namespace isa_scalar { extern const SgemmIsaKernels kSgemmKernels; }
namespace isa_avx2 { extern const SgemmIsaKernels kSgemmKernels; }
namespace isa_avx512 { extern const SgemmIsaKernels kSgemmKernels; }
// The table of active_isa(), looked up on every call. Its `direct` kernel is one thread and no
// OpenMP region: callers with their own threading (vq/fast_infer.cpp, infer/engine.cpp) use it.
const SgemmIsaKernels& sgemm_isa_kernels();

// Naive triple loop (the reference the fast kernels are tested against).
template <class T>
void gemm_reference(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
                    int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      T acc = 0;
      for (int64_t k = 0; k < K; ++k) {
        const T a = trans_a ? A[k * lda + i] : A[i * lda + k];
        const T b = trans_b ? B[j * ldb + k] : B[k * ldb + j];
        acc += a * b;
      }
      C[i * ldc + j] = (beta == T(0) ? T(0) : beta * C[i * ldc + j]) + alpha * acc;
    }
}

}  // namespace mf

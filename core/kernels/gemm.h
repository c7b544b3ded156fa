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

// ---- bf16 operands, fp32 accumulation (core/kernels/bf16_gemm.cpp, AVX512_BF16 only) ----
// Precision of a float GEMM: Fp32 (the default, everything above) or Bf16: op(A) and op(B) are
// rounded to bfloat16 (round to nearest even, denormals to zero) while being packed, products
// are accumulated in fp32 by vdpbf16ps (two k per instruction), alpha / beta / bias / ReLU are
// applied in fp32 as for Fp32. Bf16 runs only where bf16_gemm_available(); elsewhere a Bf16 call
// is the Fp32 call (a machine without AVX512_BF16 keeps fp32). Same blocking over K for any
// thread count, so results are bit-identical for 1 and 2 threads, as for Fp32.
enum class Precision : int { Fp32 = 0, Bf16 = 1 };
const char* precision_name(Precision p);  // "fp32", "bf16"
// Parses "fp32" / "bf16"; throws std::invalid_argument naming the accepted values.
Precision parse_precision(const char* name);
// True when the CPU reports AVX512_BF16 (cpuid 7.1 EAX bit 5), the OS saves the ZMM state and the
// active kernel set is avx512 (MOREFLOW_ISA=avx2 or scalar turns bf16 off too).
bool bf16_gemm_available();

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc, Precision precision);
void gemm_ex(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
             int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc,
             Epilogue epilogue, const float* bias, Precision precision);

// The GEMM of the linear and conv1d layers: the float version uses layer_precision()
// (core/precision.h, fp32 unless a training or inference run asked for bf16); the double
// version is the double gemm (gradient checks).
void layer_gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc,
                Epilogue epilogue = Epilogue::None, const float* bias = nullptr);
void layer_gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, double alpha, const double* A,
                int64_t lda, const double* B, int64_t ldb, double beta, double* C, int64_t ldc);

// Scalar reference conversion float -> bfloat16 bits: round to nearest even; a denormal input
// gives a signed zero (DAZ, as vcvtneps2bf16 and vdpbf16ps treat denormals); NaN stays a quiet
// NaN with its sign; +-Inf stays +-Inf; an overflow rounds to +-Inf.
uint16_t bf16_from_float(float x);
float float_from_bf16(uint16_t b);
// The bf16 kernels' own vector conversion of x[0:n] into y (for the test against bf16_from_float);
// false (y untouched) when bf16_gemm_available() is false.
bool bf16_convert_vector(const float* x, int64_t n, uint16_t* y);
// dot-product-throughput probe of the bf16 kernels (12 independent vdpbf16ps chains): flops done
// (2 per bf16 pair, 4 per fp32 lane per instruction); 0 when bf16 is unavailable.
int64_t bf16_dot_peak_probe(int64_t iterations, float* sink);

// Scalar reference of the Bf16 GEMM: operands rounded by bf16_from_float, products summed in fp32
// with k ascending, C = alpha*sum + beta*C (beta == 0 does not read C). The fast kernel does the
// same math but sums each k pair inside vdpbf16ps (odd k then even k) and K blocks into C.
void gemm_bf16_reference(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                         const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                         int64_t ldc);

// The bf16 kernel table (core/kernels/bf16_gemm.cpp; null when not built or not available).
// Packed layouts pair consecutive k: A block -> ceil(mc/mr) panels [ceil(kc/2)][mr][2], B block
// -> ceil(nc/nr) panels [ceil(kc/2)][nr][2] (bf16 bits; for odd kc the last pair's second
// element is 0; rows / columns past mc / nc are 0).
struct Bf16GemmKernels {
  int64_t mr, nr;      // register tile
  int64_t mc, kc, nc;  // cache blocks (elements); kc fixes the K-summation order
  void (*pack_a)(bool trans_a, const float* A, int64_t lda, int64_t mc, int64_t kc, uint16_t* pa);
  void (*pack_b)(bool trans_b, const float* B, int64_t ldb, int64_t kc, int64_t nc, uint16_t* pb);
  // C[0:mc, 0:nc] = epi(alpha * pa pb + beta C) as SgemmIsaKernels::macro_kernel
  void (*macro_kernel)(int64_t mc, int64_t nc, int64_t kc, const uint16_t* pa, const uint16_t* pb,
                       float* C, int64_t ldc, float alpha, float beta, const float* bias, int relu);
  void (*convert)(const float* x, int64_t n, uint16_t* y);
  int64_t (*dot_peak)(int64_t iterations, float* sink);
};
namespace isa_avx512bf16 { extern const Bf16GemmKernels kBf16GemmKernels; }
const Bf16GemmKernels* bf16_gemm_kernels();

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

// General matrix multiply, row-major:
//   C[M, N] = alpha * op(A) * op(B) + beta * C,   op(X) = X or X^T
// A is [M, K] (lda >= K) or, transposed, stored as [K, M] (lda >= M); likewise B is [K, N] or
// stored [N, K]. beta == 0 overwrites C without reading it (NaNs in C do not propagate).
// The float version dispatches on active_isa() to the packed, cache-blocked AVX-512 / AVX2
// micro-kernels (core/kernels/gemm_*.cpp) and runs on the OpenMP pool; results are
// bit-identical for any thread count (each C element's K-sum is done in one fixed order).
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

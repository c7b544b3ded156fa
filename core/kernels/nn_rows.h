// The per-ISA row kernels of the NN ops as a table: the bodies of core/kernels/isa_nn.cpp, one
// copy per ISA level, each serial over a range of rows of a row-major [rows, D] buffer; and the
// table of active_isa(). nn_dispatch.cpp wraps them with the OpenMP row split (nn_kernels.h); a
// caller that runs its own threads and must not enter an OpenMP region (infer/engine.cpp) calls
// a table's functions directly. Contracts (math, shapes): nn_kernels.h, under the name without
// "_rows". This header includes only <cstdint>, so the per-ISA kernel sources may include it.
#pragma once
#include <cstdint>

namespace mf {

struct NnRowKernels {
  // y = exp(x - max(x)) / sum(exp(x - max(x))) per row
  void (*softmax_forward_rows)(float* y, const float* x, int64_t rows, int64_t D);
  // dx += y * (dy - sum_j dy_j y_j)
  void (*softmax_backward_rows)(float* dx, const float* dy, const float* y, int64_t rows, int64_t D);
  // lse[r] = log(sum_j exp(x[r, j]))
  void (*logsumexp_rows)(float* lse, const float* x, int64_t rows, int64_t D);
  // y = x - max(x) - log(sum(exp(x - max(x))))
  void (*log_softmax_forward_rows)(float* y, const float* x, int64_t rows, int64_t D);
  // dx += dy - exp(y) * sum_j dy_j
  void (*log_softmax_backward_rows)(float* dx, const float* dy, const float* y, int64_t rows, int64_t D);
  // dx[r, j] += coef[r] * exp(x[r, j] - lse[r])
  void (*softmax_from_lse_accumulate_rows)(float* dx, const float* x, const float* lse, const float* coef,
                                           int64_t rows, int64_t D);
  // y = (x - mean) * rstd * gamma + beta, mean and rstd [rows] saved
  void (*layer_norm_forward_rows)(float* y, float* mean, float* rstd, const float* x, const float* gamma,
                                  const float* beta, int64_t rows, int64_t D, float eps);
  // dx += the input gradient of the line above
  void (*layer_norm_backward_input_rows)(float* dx, const float* dy, const float* x, const float* mean,
                                         const float* rstd, const float* gamma, int64_t rows, int64_t D);
  // dgamma += sum_r dy (x - mean) rstd, dbeta += sum_r dy over these rows
  void (*layer_norm_backward_params_rows)(float* dgamma, float* dbeta, const float* dy, const float* x,
                                          const float* mean, const float* rstd, int64_t rows, int64_t D);
  // index[r] = argmin_j d[r, j] (first minimum); d [rows, M]
  void (*argmin_rows)(int32_t* index, const float* d, int64_t rows, int64_t M);
};

namespace isa_scalar { extern const NnRowKernels kNnRowKernels; }
namespace isa_avx2 { extern const NnRowKernels kNnRowKernels; }
namespace isa_avx512 { extern const NnRowKernels kNnRowKernels; }

// The table of active_isa(), looked up on every call (tests switch the level).
const NnRowKernels& nn_row_kernels();

}  // namespace mf

// Kernels of the neural-network ops (core/ops/nn.h): pure functions over raw row-major buffers
// and explicit sizes; they know nothing of tensors or the tape. Forward and backward sit side by
// side; backward kernels accumulate (+=) into their gradient outputs, zeroing is the caller's.
//
// "Rows" kernels see a buffer as [rows, D] (contiguous, D the reduced/normalised last axis).
// float overloads run the SIMD bodies of core/kernels/isa_nn.cpp picked by active_isa() and
// split rows over the OpenMP pool (each row is computed by the same code whatever the thread
// count, so results are bit-identical for 1 and N threads). double overloads are plain loops,
// serial, used for gradient checks and as the precision reference of the float kernels.
//
// Not here: matrix products (gemm.h), elementwise math (other engineers' ops).
#pragma once
#include <cstdint>

#include "core/rng.h"

namespace mf {

// --- softmax family over the last axis: x, y, dy, dx are [rows, D] ---

// y = exp(x - max(x)) / sum(exp(x - max(x)))  per row
void softmax_forward(float* y, const float* x, int64_t rows, int64_t D);
void softmax_forward(double* y, const double* x, int64_t rows, int64_t D);
// dx += y * (dy - sum_j dy_j y_j)   (inverts the line above, from the saved output y)
void softmax_backward(float* dx, const float* dy, const float* y, int64_t rows, int64_t D);
void softmax_backward(double* dx, const double* dy, const double* y, int64_t rows, int64_t D);

// y = x - max(x) - log(sum(exp(x - max(x))))  per row
void log_softmax_forward(float* y, const float* x, int64_t rows, int64_t D);
void log_softmax_forward(double* y, const double* x, int64_t rows, int64_t D);
// dx += dy - exp(y) * sum_j dy_j   (from the saved output y)
void log_softmax_backward(float* dx, const float* dy, const float* y, int64_t rows, int64_t D);
void log_softmax_backward(double* dx, const double* dy, const double* y, int64_t rows, int64_t D);

// lse[r] = log(sum_j exp(x[r, j]))  (max-shifted); lse is [rows]. D must be >= 1.
void logsumexp_forward(float* lse, const float* x, int64_t rows, int64_t D);
void logsumexp_forward(double* lse, const double* x, int64_t rows, int64_t D);
// dx[r, j] += coef[r] * exp(x[r, j] - lse[r])   (the softmax part of a cross-entropy gradient;
// rows with coef[r] == 0 are skipped). coef, lse are [rows].
void softmax_from_lse_accumulate(float* dx, const float* x, const float* lse, const float* coef,
                                 int64_t rows, int64_t D);
void softmax_from_lse_accumulate(double* dx, const double* x, const double* lse, const double* coef,
                                 int64_t rows, int64_t D);

// --- layer norm over the last axis: x, y, dy, dx [rows, D]; mean, rstd [rows]; gamma, beta [D] ---

// mean = sum(x)/D, var = sum((x-mean)^2)/D (biased), rstd = 1/sqrt(var + eps),
// y = (x - mean) * rstd * gamma + beta. gamma / beta may be null (1 / 0).
void layer_norm_forward(float* y, float* mean, float* rstd, const float* x, const float* gamma,
                        const float* beta, int64_t rows, int64_t D, float eps);
void layer_norm_forward(double* y, double* mean, double* rstd, const double* x, const double* gamma,
                        const double* beta, int64_t rows, int64_t D, double eps);
// xhat = (x - mean) * rstd, g = dy * gamma:
// dx += rstd * (g - mean_j(g) - xhat * mean_j(g * xhat)). gamma may be null.
void layer_norm_backward_input(float* dx, const float* dy, const float* x, const float* mean,
                               const float* rstd, const float* gamma, int64_t rows, int64_t D);
void layer_norm_backward_input(double* dx, const double* dy, const double* x, const double* mean,
                               const double* rstd, const double* gamma, int64_t rows, int64_t D);
// dgamma[j] += sum_r dy[r, j] * xhat[r, j];  dbeta[j] += sum_r dy[r, j]  (either may be null).
// The float version reduces over a fixed partition of the rows (layer_norm_param_row_blocks),
// each block's partial computed by one thread, the partials then summed in block order: the
// result depends on rows and D only, never on the thread count.
void layer_norm_backward_params(float* dgamma, float* dbeta, const float* dy, const float* x,
                                const float* mean, const float* rstd, int64_t rows, int64_t D);
void layer_norm_backward_params(double* dgamma, double* dbeta, const double* dy, const double* x,
                                const double* mean, const double* rstd, int64_t rows, int64_t D);
// Rows per block of the partition above (a function of `rows` only; at most ~32 blocks).
int64_t layer_norm_param_row_block(int64_t rows);

// --- argmin over the last axis: d [rows, M], index [rows] ---

// index[r] = argmin_j d[r, j]; ties -> the lowest j; NaN entries are never chosen (a row of
// NaN / +inf only gives 0). M must be >= 1.
void argmin_rows_forward(int32_t* index, const float* d, int64_t rows, int64_t M);
void argmin_rows_forward(int32_t* index, const double* d, int64_t rows, int64_t M);

// --- dropout over n elements (inverted: kept elements scaled by 1/(1-p)) ---

// Element i is kept when rng.uniform_at(counter_base + i) >= p (probability 1-p);
// y[i] = keep ? x[i] / (1-p) : 0. p in [0, 1]; p == 1 drops everything.
void dropout_forward(float* y, const float* x, int64_t n, double p, const Rng& rng, uint64_t counter_base);
void dropout_forward(double* y, const double* x, int64_t n, double p, const Rng& rng, uint64_t counter_base);
// dx[i] += keep ? dy[i] / (1-p) : 0  (the mask is drawn again from the same counters).
void dropout_backward(float* dx, const float* dy, int64_t n, double p, const Rng& rng, uint64_t counter_base);
void dropout_backward(double* dx, const double* dy, int64_t n, double p, const Rng& rng, uint64_t counter_base);

// --- row gather / scatter-add: table [V, D], ids [n] (already validated to be in [0, V)) ---

// out[i, :] = table[ids[i], :];  out is [n, D]
void gather_rows_forward(float* out, const float* table, const int32_t* ids, int64_t n, int64_t D);
void gather_rows_forward(double* out, const double* table, const int32_t* ids, int64_t n, int64_t D);
// dtable[ids[i], :] += dout[i, :]  for i = 0..n-1 in this order for every element of dtable
// (threads own disjoint column ranges of dtable, so no two threads write one element and the
// sum order is that of a serial loop).
void gather_rows_backward(float* dtable, const float* dout, const int32_t* ids, int64_t n, int64_t D);
void gather_rows_backward(double* dtable, const double* dout, const int32_t* ids, int64_t n, int64_t D);

}  // namespace mf

// Dispatch of the NN kernels (nn_kernels.h): the float versions pick the ISA copy of
// isa_nn.cpp for active_isa() (the table of nn_rows.h) and split rows over the OpenMP pool in
// contiguous blocks (ggml's (ith, nth) row ranges); the double versions are plain serial loops. Dropout and the row
// gather / scatter-add are integer / memory bound and live here as plain loops for both types.
#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/kernels/isa.h"
#include "core/kernels/nn_kernels.h"
#include "core/kernels/nn_rows.h"
#include "core/parallel.h"
#include "core/pool.h"

namespace mf {

const NnRowKernels& nn_row_kernels() {
  return per_isa(active_isa(), isa_scalar::kNnRowKernels, isa_avx2::kNnRowKernels, isa_avx512::kNnRowKernels);
}

namespace {

// Calls f(r0, r1) on contiguous row blocks, one per thread, when rows * cost_per_row is worth
// it; else f(0, rows) on this thread. f must not throw (it runs inside an OpenMP region).
template <class F>
void for_row_blocks(int64_t rows, int64_t cost_per_row, F&& f) {
  if (rows <= 0) return;
  if (rows < 2 || !worth_parallel(rows * std::max<int64_t>(cost_per_row, 1)) || !team_available()) {
    f(int64_t{0}, rows);
    return;
  }
#pragma omp parallel
  {
    const int64_t nth = omp_get_num_threads(), ith = omp_get_thread_num();
    const int64_t r0 = rows * ith / nth, r1 = rows * (ith + 1) / nth;
    if (r0 < r1) f(r0, r1);
  }
}

// A row kernel of the table over row blocks of D-wide rows: y from x (forward), or dx += f(dy, y)
// (the softmax-family backwards); cost_per_row as for_row_blocks.
using RowForwardKernel = void (*)(float* y, const float* x, int64_t rows, int64_t D);
using RowBackwardKernel = void (*)(float* dx, const float* dy, const float* y, int64_t rows, int64_t D);
void run_rows(RowForwardKernel kernel, float* y, const float* x, int64_t rows, int64_t D, int64_t cost_per_row) {
  for_row_blocks(rows, cost_per_row, [&](int64_t r0, int64_t r1) { kernel(y + r0 * D, x + r0 * D, r1 - r0, D); });
}
void run_rows(RowBackwardKernel kernel, float* dx, const float* dy, const float* y, int64_t rows, int64_t D,
              int64_t cost_per_row) {
  for_row_blocks(rows, cost_per_row,
                 [&](int64_t r0, int64_t r1) { kernel(dx + r0 * D, dy + r0 * D, y + r0 * D, r1 - r0, D); });
}

// The double references' row loop of a backward: f(dx_r, dy_r, y_r), each [D], for every row r.
template <class F>
void for_each_backward_row(double* dx, const double* dy, const double* y, int64_t rows, int64_t D, F&& f) {
  for (int64_t r = 0; r < rows; ++r) f(dx + r * D, dy + r * D, y + r * D);
}

// max_j x[j] over a row [D] (-inf for D = 0)
double row_max(const double* x, int64_t D) {
  double m = -std::numeric_limits<double>::infinity();
  for (int64_t j = 0; j < D; ++j) m = std::max(m, x[j]);
  return m;
}
// log sum_j exp(x[j]) = m + log sum_j exp(x[j] - m), m = row_max(x); D > 0
double row_logsumexp(const double* x, int64_t D) {
  const double m = row_max(x, D);
  double s = 0;
  for (int64_t j = 0; j < D; ++j) s += std::exp(x[j] - m);
  return m + std::log(s);
}

// A scratch block from the pool, returned on scope exit.
template <class T>
struct PoolScratch {
  T* data;
  size_t bytes;
  explicit PoolScratch(size_t count)
      : data(static_cast<T*>(BufferPool::instance().acquire(std::max<size_t>(count, 1) * sizeof(T)))),
        bytes(std::max<size_t>(count, 1) * sizeof(T)) {}
  ~PoolScratch() { BufferPool::instance().release(data, bytes); }
  PoolScratch(const PoolScratch&) = delete;
  PoolScratch& operator=(const PoolScratch&) = delete;
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// softmax / log_softmax / logsumexp

void softmax_forward(float* y, const float* x, int64_t rows, int64_t D) {
  run_rows(nn_row_kernels().softmax_forward_rows, y, x, rows, D, 4 * D);
}
void softmax_forward(double* y, const double* x, int64_t rows, int64_t D) {
  for (int64_t r = 0; r < rows; ++r) {
    const double* xr = x + r * D;  // [D]
    double* yr = y + r * D;        // [D]
    const double m = row_max(xr, D);
    double s = 0;
    for (int64_t j = 0; j < D; ++j) s += (yr[j] = std::exp(xr[j] - m));
    for (int64_t j = 0; j < D; ++j) yr[j] /= s;
  }
}

void softmax_backward(float* dx, const float* dy, const float* y, int64_t rows, int64_t D) {
  run_rows(nn_row_kernels().softmax_backward_rows, dx, dy, y, rows, D, 3 * D);
}
void softmax_backward(double* dx, const double* dy, const double* y, int64_t rows, int64_t D) {
  for_each_backward_row(dx, dy, y, rows, D, [D](double* dxr, const double* dyr, const double* yr) {
    double s = 0;
    for (int64_t j = 0; j < D; ++j) s += dyr[j] * yr[j];
    for (int64_t j = 0; j < D; ++j) dxr[j] += yr[j] * (dyr[j] - s);
  });
}

void log_softmax_forward(float* y, const float* x, int64_t rows, int64_t D) {
  run_rows(nn_row_kernels().log_softmax_forward_rows, y, x, rows, D, 4 * D);
}
void log_softmax_forward(double* y, const double* x, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const double* xr = x + r * D;
    double* yr = y + r * D;
    const double lse = row_logsumexp(xr, D);
    for (int64_t j = 0; j < D; ++j) yr[j] = xr[j] - lse;
  }
}

void log_softmax_backward(float* dx, const float* dy, const float* y, int64_t rows, int64_t D) {
  run_rows(nn_row_kernels().log_softmax_backward_rows, dx, dy, y, rows, D, 4 * D);
}
void log_softmax_backward(double* dx, const double* dy, const double* y, int64_t rows, int64_t D) {
  for_each_backward_row(dx, dy, y, rows, D, [D](double* dxr, const double* dyr, const double* yr) {
    double s = 0;
    for (int64_t j = 0; j < D; ++j) s += dyr[j];
    for (int64_t j = 0; j < D; ++j) dxr[j] += dyr[j] - std::exp(yr[j]) * s;
  });
}

void logsumexp_forward(float* lse, const float* x, int64_t rows, int64_t D) {
  const NnRowKernels& k = nn_row_kernels();
  for_row_blocks(rows, 3 * D, [&](int64_t r0, int64_t r1) { k.logsumexp_rows(lse + r0, x + r0 * D, r1 - r0, D); });
}
void logsumexp_forward(double* lse, const double* x, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) lse[r] = row_logsumexp(x + r * D, D);
}

void softmax_from_lse_accumulate(float* dx, const float* x, const float* lse, const float* coef, int64_t rows,
                                 int64_t D) {
  const NnRowKernels& k = nn_row_kernels();
  for_row_blocks(rows, 3 * D, [&](int64_t r0, int64_t r1) {
    k.softmax_from_lse_accumulate_rows(dx + r0 * D, x + r0 * D, lse + r0, coef + r0, r1 - r0, D);
  });
}
void softmax_from_lse_accumulate(double* dx, const double* x, const double* lse, const double* coef,
                                 int64_t rows, int64_t D) {
  for (int64_t r = 0; r < rows; ++r) {
    if (coef[r] == 0.0) continue;
    for (int64_t j = 0; j < D; ++j) dx[r * D + j] += coef[r] * std::exp(x[r * D + j] - lse[r]);
  }
}

// ---------------------------------------------------------------------------------------------
// layer norm

void layer_norm_forward(float* y, float* mean, float* rstd, const float* x, const float* gamma, const float* beta,
                        int64_t rows, int64_t D, float eps) {
  const NnRowKernels& k = nn_row_kernels();
  for_row_blocks(rows, 4 * D, [&](int64_t r0, int64_t r1) {
    k.layer_norm_forward_rows(y + r0 * D, mean + r0, rstd + r0, x + r0 * D, gamma, beta, r1 - r0, D, eps);
  });
}
void layer_norm_forward(double* y, double* mean, double* rstd, const double* x, const double* gamma,
                        const double* beta, int64_t rows, int64_t D, double eps) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const double* xr = x + r * D;
    double* yr = y + r * D;
    double mu = 0;
    for (int64_t j = 0; j < D; ++j) mu += xr[j];
    mu /= static_cast<double>(D);
    double var = 0;
    for (int64_t j = 0; j < D; ++j) var += (xr[j] - mu) * (xr[j] - mu);
    var /= static_cast<double>(D);
    const double rs = 1.0 / std::sqrt(var + eps);
    mean[r] = mu;
    rstd[r] = rs;
    for (int64_t j = 0; j < D; ++j) {
      double t = (xr[j] - mu) * rs;
      if (gamma) t *= gamma[j];
      if (beta) t += beta[j];
      yr[j] = t;
    }
  }
}

void layer_norm_backward_input(float* dx, const float* dy, const float* x, const float* mean, const float* rstd,
                               const float* gamma, int64_t rows, int64_t D) {
  const NnRowKernels& k = nn_row_kernels();
  for_row_blocks(rows, 6 * D, [&](int64_t r0, int64_t r1) {
    k.layer_norm_backward_input_rows(dx + r0 * D, dy + r0 * D, x + r0 * D, mean + r0, rstd + r0, gamma, r1 - r0, D);
  });
}
void layer_norm_backward_input(double* dx, const double* dy, const double* x, const double* mean,
                               const double* rstd, const double* gamma, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const double *dyr = dy + r * D, *xr = x + r * D;
    double* dxr = dx + r * D;
    double sum_g = 0, sum_gx = 0;
    for (int64_t j = 0; j < D; ++j) {
      const double g = dyr[j] * (gamma ? gamma[j] : 1.0);
      sum_g += g;
      sum_gx += g * (xr[j] - mean[r]) * rstd[r];
    }
    const double mean_g = sum_g / static_cast<double>(D), mean_gx = sum_gx / static_cast<double>(D);
    for (int64_t j = 0; j < D; ++j) {
      const double g = dyr[j] * (gamma ? gamma[j] : 1.0);
      const double xhat = (xr[j] - mean[r]) * rstd[r];
      dxr[j] += rstd[r] * (g - mean_g - xhat * mean_gx);
    }
  }
}

int64_t layer_norm_param_row_block(int64_t rows) {
  constexpr int64_t kMinRowsPerBlock = 64, kMaxBlocks = 32;
  return std::max<int64_t>(kMinRowsPerBlock, (rows + kMaxBlocks - 1) / kMaxBlocks);
}

void layer_norm_backward_params(float* dgamma, float* dbeta, const float* dy, const float* x, const float* mean,
                                const float* rstd, int64_t rows, int64_t D) {
  if ((!dgamma && !dbeta) || rows <= 0 || D <= 0) return;
  const NnRowKernels& k = nn_row_kernels();
  const int64_t block = layer_norm_param_row_block(rows);
  const int64_t nblocks = (rows + block - 1) / block;
  if (nblocks == 1) {
    k.layer_norm_backward_params_rows(dgamma, dbeta, dy, x, mean, rstd, rows, D);
    return;
  }
  // partial_dgamma, partial_dbeta: [nblocks, D] each, block b summing rows [b*block, (b+1)*block).
  PoolScratch<float> scratch(static_cast<size_t>(2 * nblocks * D));
  float* partial_dgamma = scratch.data;
  float* partial_dbeta = scratch.data + nblocks * D;
  std::memset(scratch.data, 0, sizeof(float) * 2 * nblocks * D);
  const bool parallel = worth_parallel(rows * D * 3) && !omp_in_parallel();
  parallel_for(nblocks, parallel, [&](int64_t b) {
    const int64_t r0 = b * block, n = std::min(rows, r0 + block) - r0;
    k.layer_norm_backward_params_rows(dgamma ? partial_dgamma + b * D : nullptr, dbeta ? partial_dbeta + b * D : nullptr,
                                      dy + r0 * D, x + r0 * D, mean + r0, rstd + r0, n, D);
  });
  // Sum the partials in block order (the same order for any thread count).
  for (int64_t b = 0; b < nblocks; ++b)
    for (int64_t j = 0; j < D; ++j) {
      if (dgamma) dgamma[j] += partial_dgamma[b * D + j];
      if (dbeta) dbeta[j] += partial_dbeta[b * D + j];
    }
}
void layer_norm_backward_params(double* dgamma, double* dbeta, const double* dy, const double* x,
                                const double* mean, const double* rstd, int64_t rows, int64_t D) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t j = 0; j < D; ++j) {
      const double g = dy[r * D + j];
      if (dgamma) dgamma[j] += g * (x[r * D + j] - mean[r]) * rstd[r];
      if (dbeta) dbeta[j] += g;
    }
}

// ---------------------------------------------------------------------------------------------
// argmin

namespace {
// The serial scan the SIMD kernel reproduces: strict < from (+inf, 0).
template <class T>
void argmin_rows_plain(int32_t* index, const T* d, int64_t rows, int64_t M) {
  for (int64_t r = 0; r < rows; ++r) {
    const T* dr = d + r * M;
    T best = std::numeric_limits<T>::infinity();
    int64_t bi = 0;
    for (int64_t j = 0; j < M; ++j)
      if (dr[j] < best) {
        best = dr[j];
        bi = j;
      }
    index[r] = static_cast<int32_t>(bi);
  }
}
}  // namespace

void argmin_rows_forward(int32_t* index, const float* d, int64_t rows, int64_t M) {
  if (M > (int64_t{1} << 24)) {  // indices would not be exact in float lanes
    argmin_rows_plain(index, d, rows, M);
    return;
  }
  const NnRowKernels& k = nn_row_kernels();
  for_row_blocks(rows, 2 * M, [&](int64_t r0, int64_t r1) { k.argmin_rows(index + r0, d + r0 * M, r1 - r0, M); });
}
void argmin_rows_forward(int32_t* index, const double* d, int64_t rows, int64_t M) {
  argmin_rows_plain(index, d, rows, M);
}

// ---------------------------------------------------------------------------------------------
// dropout

namespace {
// Visits i in [i0, i1) with keep(i) = uniform_at(counter_base + i) >= p, computing one Philox
// block per 4 consecutive counters (the same words Rng::u32_at would return).
template <class F>
void for_dropout_mask(int64_t i0, int64_t i1, double p, const Rng& rng, uint64_t counter_base, F&& f) {
  uint64_t block = ~uint64_t{0};
  std::array<uint32_t, 4> words{};
  for (int64_t i = i0; i < i1; ++i) {
    const uint64_t c = counter_base + static_cast<uint64_t>(i);
    if ((c >> 2) != block) {
      block = c >> 2;
      words = philox4x32(rng.key(), rng.stream(), block);
    }
    // Same expression as Rng::uniform_at.
    const float u = static_cast<float>(words[c & 3] >> 8) * (1.0f / 16777216.0f);
    f(i, static_cast<double>(u) >= p);
  }
}

template <class T>
void dropout_apply(T* out, const T* in, int64_t n, double p, const Rng& rng, uint64_t counter_base, bool accumulate) {
  const T scale = p < 1.0 ? static_cast<T>(1.0 / (1.0 - p)) : T(0);
  for_row_blocks(n, 8, [&](int64_t i0, int64_t i1) {
    for_dropout_mask(i0, i1, p, rng, counter_base, [&](int64_t i, bool keep) {
      const T v = keep ? in[i] * scale : T(0);
      if (accumulate) out[i] += v;
      else out[i] = v;
    });
  });
}
}  // namespace

void dropout_forward(float* y, const float* x, int64_t n, double p, const Rng& rng, uint64_t counter_base) {
  dropout_apply(y, x, n, p, rng, counter_base, false);
}
void dropout_forward(double* y, const double* x, int64_t n, double p, const Rng& rng, uint64_t counter_base) {
  dropout_apply(y, x, n, p, rng, counter_base, false);
}
void dropout_backward(float* dx, const float* dy, int64_t n, double p, const Rng& rng, uint64_t counter_base) {
  dropout_apply(dx, dy, n, p, rng, counter_base, true);
}
void dropout_backward(double* dx, const double* dy, int64_t n, double p, const Rng& rng, uint64_t counter_base) {
  dropout_apply(dx, dy, n, p, rng, counter_base, true);
}

// ---------------------------------------------------------------------------------------------
// row gather / scatter-add

namespace {
template <class T>
void gather_rows_forward_impl(T* out, const T* table, const int32_t* ids, int64_t n, int64_t D) {
  for_row_blocks(n, D, [&](int64_t i0, int64_t i1) {
    for (int64_t i = i0; i < i1; ++i) std::memcpy(out + i * D, table + static_cast<int64_t>(ids[i]) * D, sizeof(T) * D);
  });
}

template <class T>
void gather_rows_backward_impl(T* dtable, const T* dout, const int32_t* ids, int64_t n, int64_t D) {
  // Threads own column ranges [c0, c1) of dtable and scan all ids in order: every element of
  // dtable receives its terms in the order i = 0..n-1, as in the serial loop.
  constexpr int64_t kMinColumns = 16;  // one cache line of floats per thread at least
  if (D <= 0 || n <= 0) return;
  const bool parallel = D >= 2 * kMinColumns && worth_parallel(n * D);
  parallel_region(parallel, [&](int64_t ith, int64_t nth) {
    const int64_t chunks = (D + kMinColumns - 1) / kMinColumns;
    const int64_t c0 = std::min(D, chunks * ith / nth * kMinColumns);
    const int64_t c1 = std::min(D, chunks * (ith + 1) / nth * kMinColumns);
    for (int64_t i = 0; i < n && c0 < c1; ++i) {
      T* dst = dtable + static_cast<int64_t>(ids[i]) * D;
      const T* src = dout + i * D;
      for (int64_t j = c0; j < c1; ++j) dst[j] += src[j];
    }
  });
}
}  // namespace

void gather_rows_forward(float* out, const float* table, const int32_t* ids, int64_t n, int64_t D) {
  gather_rows_forward_impl(out, table, ids, n, D);
}
void gather_rows_forward(double* out, const double* table, const int32_t* ids, int64_t n, int64_t D) {
  gather_rows_forward_impl(out, table, ids, n, D);
}
void gather_rows_backward(float* dtable, const float* dout, const int32_t* ids, int64_t n, int64_t D) {
  gather_rows_backward_impl(dtable, dout, ids, n, D);
}
void gather_rows_backward(double* dtable, const double* dout, const int32_t* ids, int64_t n, int64_t D) {
  gather_rows_backward_impl(dtable, dout, ids, n, D);
}

}  // namespace mf

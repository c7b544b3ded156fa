// SIMD bodies of the row-wise NN kernels (softmax, log_softmax, logsumexp, layer norm, argmin),
// compiled once per ISA level into mf::isa_scalar / isa_avx2 / isa_avx512 (cmake/MultiIsa.cmake).
// Each function is serial over a range of rows; nn_dispatch.cpp picks the ISA and splits the rows
// over threads. One body over the vf helpers of simd.h: whole vectors, then one partial vector
// for the tail (loaded through a padded lane buffer), so the tail runs the same math (vexp) as
// the body. The scalar copy (kVecWidth 1) is the reference the tests compare the others with.
// Contracts (math, shapes) are documented in nn_kernels.h; this file includes only simd.h and
// nn_rows.h (the table type, a plain struct).
#include <cmath>
#include <cstdint>

// GCC 12 warns "'__Y' may be used uninitialized" inside its own AVX-512 headers
// (_mm512_undefined_ps self-initialisation, GCC bug 105593); the pragma must precede them.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include "core/kernels/nn_rows.h"
#include "core/kernels/simd.h"

namespace mf::MF_ISA_NS {

namespace {

constexpr float kNegInf = -INFINITY;

// The first n (0 < n < kVecWidth) floats at p in the low lanes, `pad` in the others.
inline vf load_tail(const float* p, int64_t n, float pad) {
  float lanes[kVecWidth];
  for (int l = 0; l < kVecWidth; ++l) lanes[l] = l < n ? p[l] : pad;
  return vload(lanes);
}
// Stores the first n lanes of v at p.
inline void store_tail(float* p, vf v, int64_t n) {
  float lanes[kVecWidth];
  vstore(lanes, v);
  for (int64_t l = 0; l < n; ++l) p[l] = lanes[l];
}
// v with lanes n.. set to 0.
inline vf zero_lanes_from(vf v, int64_t n) {
  float lanes[kVecWidth];
  vstore(lanes, v);
  for (int64_t l = n; l < kVecWidth; ++l) lanes[l] = 0.0f;
  return vload(lanes);
}

// max_j x[j]   (x [D], D >= 1)
inline float row_max(const float* x, int64_t D) {
  vf m = vset1(kNegInf);
  int64_t j = 0;
  for (; j + kVecWidth <= D; j += kVecWidth) m = vmax(m, vload(x + j));
  if (j < D) m = vmax(m, load_tail(x + j, D - j, kNegInf));
  return vreduce_max(m);
}

// sum_j exp(x[j] - shift); when e != null also stores e[j] = exp(x[j] - shift).
inline float row_sum_exp(float* e, const float* x, float shift, int64_t D) {
  const vf vs = vset1(shift);
  vf acc = vzero();
  int64_t j = 0;
  for (; j + kVecWidth <= D; j += kVecWidth) {
    const vf ej = vexp(vsub(vload(x + j), vs));
    if (e) vstore(e + j, ej);
    acc = vadd(acc, ej);
  }
  if (j < D) {
    const vf ej = zero_lanes_from(vexp(vsub(load_tail(x + j, D - j, shift), vs)), D - j);
    if (e) store_tail(e + j, ej, D - j);
    acc = vadd(acc, ej);
  }
  return vreduce_add(acc);
}

// sum_j a[j] * b[j]   (b == null: sum_j a[j])
inline float row_dot(const float* a, const float* b, int64_t D) {
  vf acc = vzero();
  int64_t j = 0;
  for (; j + kVecWidth <= D; j += kVecWidth)
    acc = b ? vfmadd(vload(a + j), vload(b + j), acc) : vadd(acc, vload(a + j));
  if (j < D) {
    const vf at = load_tail(a + j, D - j, 0.0f);
    acc = b ? vfmadd(at, load_tail(b + j, D - j, 0.0f), acc) : vadd(acc, at);
  }
  return vreduce_add(acc);
}

}  // namespace

// y = exp(x - max) / sum exp(x - max)
void softmax_forward_rows(float* y, const float* x, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * D;  // [D]
    float* yr = y + r * D;        // [D]
    const float sum = row_sum_exp(yr, xr, row_max(xr, D), D);
    const vf inv = vset1(1.0f / sum);
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth) vstore(yr + j, vmul(vload(yr + j), inv));
    if (j < D) store_tail(yr + j, vmul(load_tail(yr + j, D - j, 0.0f), inv), D - j);
  }
}

// dx += y * (dy - sum(dy * y))
void softmax_backward_rows(float* dx, const float* dy, const float* y, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const float* dyr = dy + r * D;
    const float* yr = y + r * D;
    float* dxr = dx + r * D;
    const vf s = vset1(row_dot(dyr, yr, D));
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth)
      vstore(dxr + j, vfmadd(vload(yr + j), vsub(vload(dyr + j), s), vload(dxr + j)));
    if (j < D) {
      const int64_t n = D - j;
      const vf t = vfmadd(load_tail(yr + j, n, 0.0f), vsub(load_tail(dyr + j, n, 0.0f), s), load_tail(dxr + j, n, 0.0f));
      store_tail(dxr + j, t, n);
    }
  }
}

// lse = max + log(sum exp(x - max))
void logsumexp_rows(float* lse, const float* x, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * D;
    const float m = row_max(xr, D);
    lse[r] = m + std::log(row_sum_exp(nullptr, xr, m, D));
  }
}

// y = x - lse(x)
void log_softmax_forward_rows(float* y, const float* x, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * D;
    float* yr = y + r * D;
    const float m = row_max(xr, D);
    const vf lse = vset1(m + std::log(row_sum_exp(nullptr, xr, m, D)));
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth) vstore(yr + j, vsub(vload(xr + j), lse));
    if (j < D) store_tail(yr + j, vsub(load_tail(xr + j, D - j, 0.0f), lse), D - j);
  }
}

// dx += dy - exp(y) * sum(dy)
void log_softmax_backward_rows(float* dx, const float* dy, const float* y, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const float* dyr = dy + r * D;
    const float* yr = y + r * D;
    float* dxr = dx + r * D;
    const vf s = vset1(row_dot(dyr, nullptr, D));
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth)
      vstore(dxr + j, vadd(vload(dxr + j), vfnmadd(vexp(vload(yr + j)), s, vload(dyr + j))));
    if (j < D) {
      const int64_t n = D - j;
      const vf t = vadd(load_tail(dxr + j, n, 0.0f),
                        vfnmadd(vexp(load_tail(yr + j, n, 0.0f)), s, load_tail(dyr + j, n, 0.0f)));
      store_tail(dxr + j, t, n);
    }
  }
}

// dx += coef * exp(x - lse)   (rows with coef == 0 skipped)
void softmax_from_lse_accumulate_rows(float* dx, const float* x, const float* lse, const float* coef,
                                      int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    if (coef[r] == 0.0f) continue;
    const float* xr = x + r * D;
    float* dxr = dx + r * D;
    const vf l = vset1(lse[r]), c = vset1(coef[r]);
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth)
      vstore(dxr + j, vfmadd(c, vexp(vsub(vload(xr + j), l)), vload(dxr + j)));
    if (j < D) {
      const int64_t n = D - j;
      store_tail(dxr + j, vfmadd(c, vexp(vsub(load_tail(xr + j, n, 0.0f), l)), load_tail(dxr + j, n, 0.0f)), n);
    }
  }
}

// mean, rstd per row; y = (x - mean) * rstd * gamma + beta
void layer_norm_forward_rows(float* y, float* mean, float* rstd, const float* x, const float* gamma,
                             const float* beta, int64_t rows, int64_t D, float eps) {
  if (D <= 0) return;
  const float inv_d = 1.0f / static_cast<float>(D);
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * D;
    float* yr = y + r * D;
    const float mu = row_dot(xr, nullptr, D) * inv_d;
    const vf vmu = vset1(mu);
    vf acc = vzero();  // sum (x - mean)^2: two passes, no cancellation
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth) {
      const vf c = vsub(vload(xr + j), vmu);
      acc = vfmadd(c, c, acc);
    }
    if (j < D) {
      const vf c = zero_lanes_from(vsub(load_tail(xr + j, D - j, 0.0f), vmu), D - j);
      acc = vfmadd(c, c, acc);
    }
    const float rs = 1.0f / std::sqrt(vreduce_add(acc) * inv_d + eps);
    mean[r] = mu;
    rstd[r] = rs;
    const vf vrs = vset1(rs);
    j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth) {
      vf t = vmul(vsub(vload(xr + j), vmu), vrs);
      if (gamma) t = vmul(t, vload(gamma + j));
      if (beta) t = vadd(t, vload(beta + j));
      vstore(yr + j, t);
    }
    if (j < D) {
      const int64_t n = D - j;
      vf t = vmul(vsub(load_tail(xr + j, n, 0.0f), vmu), vrs);
      if (gamma) t = vmul(t, load_tail(gamma + j, n, 0.0f));
      if (beta) t = vadd(t, load_tail(beta + j, n, 0.0f));
      store_tail(yr + j, t, n);
    }
  }
}

// g = dy * gamma, xhat = (x - mean) * rstd: dx += rstd * (g - mean(g) - xhat * mean(g * xhat))
void layer_norm_backward_input_rows(float* dx, const float* dy, const float* x, const float* mean,
                                    const float* rstd, const float* gamma, int64_t rows, int64_t D) {
  if (D <= 0) return;
  const float inv_d = 1.0f / static_cast<float>(D);
  for (int64_t r = 0; r < rows; ++r) {
    const float* dyr = dy + r * D;
    const float* xr = x + r * D;
    float* dxr = dx + r * D;
    const vf vmu = vset1(mean[r]), vrs = vset1(rstd[r]);
    vf sum_g = vzero(), sum_gx = vzero();
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth) {
      vf g = vload(dyr + j);
      if (gamma) g = vmul(g, vload(gamma + j));
      const vf xhat = vmul(vsub(vload(xr + j), vmu), vrs);
      sum_g = vadd(sum_g, g);
      sum_gx = vfmadd(g, xhat, sum_gx);
    }
    if (j < D) {
      const int64_t n = D - j;
      vf g = load_tail(dyr + j, n, 0.0f);  // padded lanes: g = 0, so they add nothing
      if (gamma) g = vmul(g, load_tail(gamma + j, n, 0.0f));
      const vf xhat = vmul(vsub(load_tail(xr + j, n, 0.0f), vmu), vrs);
      sum_g = vadd(sum_g, g);
      sum_gx = vfmadd(g, xhat, sum_gx);
    }
    const vf mean_g = vset1(vreduce_add(sum_g) * inv_d);
    const vf mean_gx = vset1(vreduce_add(sum_gx) * inv_d);
    j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth) {
      vf g = vload(dyr + j);
      if (gamma) g = vmul(g, vload(gamma + j));
      const vf xhat = vmul(vsub(vload(xr + j), vmu), vrs);
      const vf t = vfnmadd(xhat, mean_gx, vsub(g, mean_g));
      vstore(dxr + j, vfmadd(vrs, t, vload(dxr + j)));
    }
    if (j < D) {
      const int64_t n = D - j;
      vf g = load_tail(dyr + j, n, 0.0f);
      if (gamma) g = vmul(g, load_tail(gamma + j, n, 0.0f));
      const vf xhat = vmul(vsub(load_tail(xr + j, n, 0.0f), vmu), vrs);
      const vf t = vfnmadd(xhat, mean_gx, vsub(g, mean_g));
      store_tail(dxr + j, vfmadd(vrs, t, load_tail(dxr + j, n, 0.0f)), n);
    }
  }
}

// dgamma += sum_r dy * xhat, dbeta += sum_r dy over the given rows, in row order
void layer_norm_backward_params_rows(float* dgamma, float* dbeta, const float* dy, const float* x,
                                     const float* mean, const float* rstd, int64_t rows, int64_t D) {
  if (D <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    const float* dyr = dy + r * D;
    const float* xr = x + r * D;
    const vf vmu = vset1(mean[r]), vrs = vset1(rstd[r]);
    int64_t j = 0;
    for (; j + kVecWidth <= D; j += kVecWidth) {
      const vf g = vload(dyr + j);
      if (dgamma) vstore(dgamma + j, vfmadd(g, vmul(vsub(vload(xr + j), vmu), vrs), vload(dgamma + j)));
      if (dbeta) vstore(dbeta + j, vadd(vload(dbeta + j), g));
    }
    if (j < D) {
      const int64_t n = D - j;
      const vf g = load_tail(dyr + j, n, 0.0f);
      if (dgamma)
        store_tail(dgamma + j, vfmadd(g, vmul(vsub(load_tail(xr + j, n, 0.0f), vmu), vrs), load_tail(dgamma + j, n, 0.0f)), n);
      if (dbeta) store_tail(dbeta + j, vadd(load_tail(dbeta + j, n, 0.0f), g), n);
    }
  }
}

// index[r] = argmin_j d[r, j], ties -> lowest j. Each lane keeps the first minimum of its
// stride-kVecWidth subsequence (strict <); lanes are then merged by (value, index) and the tail
// scanned in order, so the result equals the serial scan. Indices ride in float lanes, exact
// below 2^24 (the dispatcher routes larger M to a plain loop).
void argmin_rows(int32_t* index, const float* d, int64_t rows, int64_t M) {
  float iota[kVecWidth];
  for (int l = 0; l < kVecWidth; ++l) iota[l] = static_cast<float>(l);
  const vf lane_offset = vload(iota);
  for (int64_t r = 0; r < rows; ++r) {
    const float* dr = d + r * M;
    vf best = vset1(INFINITY), best_index = vzero();
    int64_t j = 0;
    for (; j + kVecWidth <= M; j += kVecWidth) {
      const vf v = vload(dr + j);
      const vf is_less = vgt_mask(best, v);  // 1 where v < best (false for NaN)
      const vf candidate = vadd(vset1(static_cast<float>(j)), lane_offset);
      best_index = vfmadd(is_less, vsub(candidate, best_index), best_index);  // exact: integers < 2^24
      best = vmin(v, best);  // v where v < best, else best (also for NaN v)
    }
    float lane_best[kVecWidth], lane_index[kVecWidth];
    vstore(lane_best, best);
    vstore(lane_index, best_index);
    float b = INFINITY;
    int64_t bi = 0;
    for (int l = 0; l < kVecWidth; ++l) {
      const int64_t li = static_cast<int64_t>(lane_index[l]);
      if (lane_best[l] < b || (lane_best[l] == b && li < bi)) {
        b = lane_best[l];
        bi = li;
      }
    }
    for (; j < M; ++j)
      if (dr[j] < b) {
        b = dr[j];
        bi = j;
      }
    index[r] = static_cast<int32_t>(bi);
  }
}

extern const NnRowKernels kNnRowKernels = {
    softmax_forward_rows,           softmax_backward_rows,          logsumexp_rows,
    log_softmax_forward_rows,       log_softmax_backward_rows,      softmax_from_lse_accumulate_rows,
    layer_norm_forward_rows,        layer_norm_backward_input_rows, layer_norm_backward_params_rows,
    argmin_rows,
};

}  // namespace mf::MF_ISA_NS

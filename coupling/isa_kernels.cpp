// The SIMD kernels of the coupling module, compiled three times (cmake/MultiIsa.cmake: scalar,
// AVX2+FMA, AVX-512) into mf::isa_scalar / mf::isa_avx2 / mf::isa_avx512; coupling/kernels_dispatch.cpp
// picks one copy at run time. Pure functions over raw row-major pointers; they know nothing of
// tensors, threads or errors (the callers validate and split rows across threads).
//
// Two lane types:
//   vf  float lanes from core/kernels/simd.h (cost matrices, argmin, the finiteness scan);
//   vd  double lanes for the assignment solver, which must stay in double precision to be exact.
//       simd.h has no double type yet, so vd is a GCC vector extension (`vector_size`): generic
//       operators (+, <, ?:) that the compiler lowers with this copy's -m flags — no intrinsics,
//       no ISA-specific code here. At level 0 vd is a plain double (one lane).
// Every solver kernel does the same double operations in the same order at every level, and
// its min/argmin is exact, so the solver's result is bit-identical across ISA levels.
//
// Includes only C headers and simd.h (see the rule in cmake/MultiIsa.cmake).
#include <cstdint>
#include <cstring>

// GCC 12 reports -Wmaybe-uninitialized inside avx512fintrin.h's _mm512_undefined_ps() (the
// `__Y = __Y` idiom) when min/max intrinsics are inlined here: a false positive (GCC bug 105593).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "core/kernels/simd.h"

namespace mf::MF_ISA_NS {

// ------------------------------------------------------------------------------------------
// Double lanes
// ------------------------------------------------------------------------------------------
#if MF_ISA_LEVEL >= 1
constexpr int kLanesD = kVecWidth / 2;  // 8 (AVX-512) or 4 (AVX2)
typedef double vd __attribute__((vector_size(kLanesD * sizeof(double))));
typedef float vdf __attribute__((vector_size(kLanesD * sizeof(float))));  // kLanesD floats
inline vd vd_load(const double* p) {
  vd x;
  std::memcpy(&x, p, sizeof x);
  return x;
}
inline void vd_store(double* p, vd x) { std::memcpy(p, &x, sizeof x); }
// kLanesD floats widened to double (exact)
inline vd vd_load_float(const float* p) {
  vdf f;
  std::memcpy(&f, p, sizeof f);
  return __builtin_convertvector(f, vd);
}
inline vd vd_set1(double x) { return vd{} + x; }
inline vd vd_iota() {
  vd x{};
  for (int k = 0; k < kLanesD; ++k) x[k] = k;
  return x;
}
// a < b ? x : y, lane by lane
inline vd vd_select_lt(vd a, vd b, vd x, vd y) { return a < b ? x : y; }
inline double vd_lane(vd x, int k) { return x[k]; }
#else
constexpr int kLanesD = 1;
using vd = double;
inline vd vd_load(const double* p) { return *p; }
inline void vd_store(double* p, vd x) { *p = x; }
inline vd vd_load_float(const float* p) { return static_cast<double>(*p); }
inline vd vd_set1(double x) { return x; }
inline vd vd_iota() { return 0.0; }
inline vd vd_select_lt(vd a, vd b, vd x, vd y) { return a < b ? x : y; }
inline double vd_lane(vd x, int) { return x; }
#endif

constexpr double kInf = __builtin_inf();

// (value, index) pair order used by every argmin here: smaller value, then smaller index.
inline bool before(double a, int64_t ia, double b, int64_t ib) {
  return ia >= 0 && (ib < 0 || a < b || (a == b && ia < ib));
}

// ------------------------------------------------------------------------------------------
// Assignment solver (coupling/lsap.cpp)
// ------------------------------------------------------------------------------------------

// One step of the shortest-augmenting-path search (Crouse 2016, the inner loop of Alg. 4),
// over all m columns of the visited row at once:
//   r_j = (base + c_j) - v_j,   base = min_val - u_row
//   if r_j < spc_j:  spc_j = r_j, path_j = row
// and the smallest spc over all columns (*col_all, *min_all) and over the free columns
// (spc_j + free_penalty_j, penalty 0 for a free column and +inf for an assigned one), ties to
// the lowest index. Visited columns carry v_j = -inf (so r_j = +inf never relaxes them) and
// spc_j = +inf (so they are never chosen again); a column with spc_j = +inf is never reported.
//   cost_row [m] float, v [m], free_penalty [m], spc [m] (in/out), path [m] (in/out, row ids)
void lsap_relax(const float* cost_row, const double* v, const double* free_penalty, double* spc,
                double* path, int64_t m, double base, double row, int64_t* col_all, double* min_all,
                int64_t* col_free, double* min_free) {
  const vd vbase = vd_set1(base), vrow = vd_set1(row), vinf = vd_set1(kInf);
  const vd vstep = vd_set1(kLanesD);
  vd best = vinf, best_idx = vd_set1(-1.0), fbest = vinf, fbest_idx = vd_set1(-1.0);
  vd idx = vd_iota();
  int64_t j = 0;
  for (; j + kLanesD <= m; j += kLanesD) {
    const vd r = (vbase + vd_load_float(cost_row + j)) - vd_load(v + j);
    vd s = vd_load(spc + j);
    const vd p = vd_select_lt(r, s, vrow, vd_load(path + j));
    s = vd_select_lt(r, s, r, s);
    vd_store(spc + j, s);
    vd_store(path + j, p);
    best_idx = vd_select_lt(s, best, idx, best_idx);
    best = vd_select_lt(s, best, s, best);
    const vd sf = s + vd_load(free_penalty + j);
    fbest_idx = vd_select_lt(sf, fbest, idx, fbest_idx);
    fbest = vd_select_lt(sf, fbest, sf, fbest);
    idx = idx + vstep;
  }
  // Lanes -> one (value, index); each lane holds its first minimum, so the pair order gives the
  // first minimum overall. The scalar tail has larger indices, so strict < keeps that rule.
  double b = kInf, fb = kInf;
  int64_t bi = -1, fbi = -1;
  for (int k = 0; k < kLanesD; ++k) {
    const double val = vd_lane(best, k), fval = vd_lane(fbest, k);
    const int64_t vi = static_cast<int64_t>(vd_lane(best_idx, k));
    const int64_t fvi = static_cast<int64_t>(vd_lane(fbest_idx, k));
    if (before(val, vi, b, bi)) b = val, bi = vi;
    if (before(fval, fvi, fb, fbi)) fb = fval, fbi = fvi;
  }
  for (; j < m; ++j) {
    const double r = (base + static_cast<double>(cost_row[j])) - v[j];
    double s = spc[j];
    if (r < s) {
      s = r;
      spc[j] = r;
      path[j] = row;
    }
    if (s < b) b = s, bi = j;
    const double sf = s + free_penalty[j];
    if (sf < fb) fb = sf, fbi = j;
  }
  *col_all = bi;
  *min_all = b;
  *col_free = fbi;
  *min_free = fb;
}

// The two smallest reduced costs h_j = c_j - v_j of one row (pair order: value, then index):
//   *min1 = h_{j1} <= *min2 = h_{j2}, j1 != j2 (j2 = -1, min2 = +inf when m == 1).
// Used by the Jonker–Volgenant warm start (reduction transfer, augmenting row reduction).
//   cost_row [m] float, v [m]
void lsap_row_two_min(const float* cost_row, const double* v, int64_t m, double* min1, int64_t* j1,
                      double* min2, int64_t* j2) {
  const vd vinf = vd_set1(kInf), vstep = vd_set1(kLanesD);
  vd a1 = vinf, a2 = vinf, i1 = vd_set1(-1.0), i2 = vd_set1(-1.0);
  vd idx = vd_iota();
  int64_t j = 0;
  for (; j + kLanesD <= m; j += kLanesD) {
    const vd h = vd_load_float(cost_row + j) - vd_load(v + j);
    // h < a1: (a2, i2) = (a1, i1), (a1, i1) = (h, idx);  else h < a2: (a2, i2) = (h, idx)
    const vd a2_new = vd_select_lt(h, a1, a1, vd_select_lt(h, a2, h, a2));
    const vd i2_new = vd_select_lt(h, a1, i1, vd_select_lt(h, a2, idx, i2));
    i1 = vd_select_lt(h, a1, idx, i1);
    a1 = vd_select_lt(h, a1, h, a1);
    a2 = a2_new;
    i2 = i2_new;
    idx = idx + vstep;
  }
  // Merge the per-lane top-2 lists (each lane's list is its top 2 in pair order).
  double b1 = kInf, b2 = kInf;
  int64_t k1 = -1, k2 = -1;
  auto push = [&](double val, int64_t vi) {
    if (vi < 0) return;
    if (before(val, vi, b1, k1)) {
      b2 = b1, k2 = k1;
      b1 = val, k1 = vi;
    } else if (before(val, vi, b2, k2)) {
      b2 = val, k2 = vi;
    }
  };
  for (int k = 0; k < kLanesD; ++k) {
    push(vd_lane(a1, k), static_cast<int64_t>(vd_lane(i1, k)));
    push(vd_lane(a2, k), static_cast<int64_t>(vd_lane(i2, k)));
  }
  for (; j < m; ++j) push(static_cast<double>(cost_row[j]) - v[j], j);
  *min1 = b1;
  *j1 = k1;
  *min2 = b2;
  *j2 = k2;
}

// Column minima, one row at a time (row-major friendly):
//   if c_j < col_min_j: col_min_j = c_j, col_argmin_j = row     (first row wins ties)
//   cost_row [m] float, col_min [m], col_argmin [m] (row ids as doubles)
void lsap_column_min_update(const float* cost_row, int64_t m, double row, double* col_min,
                            double* col_argmin) {
  const vd vrow = vd_set1(row);
  int64_t j = 0;
  for (; j + kLanesD <= m; j += kLanesD) {
    const vd c = vd_load_float(cost_row + j), cm = vd_load(col_min + j);
    vd_store(col_argmin + j, vd_select_lt(c, cm, vrow, vd_load(col_argmin + j)));
    vd_store(col_min + j, vd_select_lt(c, cm, c, cm));
  }
  for (; j < m; ++j) {
    const double c = cost_row[j];
    if (c < col_min[j]) {
      col_min[j] = c;
      col_argmin[j] = row;
    }
  }
}

// Index of the first non-finite (NaN, +-Inf) value of x[count], or -1: x*0 is 0 for every finite
// x and NaN otherwise, so a block sums to NaN exactly when it holds a bad value.
int64_t first_nonfinite(const float* x, int64_t count) {
  constexpr int64_t kBlock = 1024;
  const vf zero = vzero();
  for (int64_t start = 0; start < count; start += kBlock) {
    const int64_t end = start + kBlock < count ? start + kBlock : count;
    vf acc = vzero();
    int64_t i = start;
    for (; i + kVecWidth <= end; i += kVecWidth) acc = vadd(acc, vmul(vload(x + i), zero));
    float s = vreduce_add(acc);
    for (; i < end; ++i) s += x[i] * 0.0f;
    if (s != s) {
      for (i = start; i < end; ++i)
        if (x[i] * 0.0f != 0.0f) return i;
    }
  }
  return -1;
}

// ------------------------------------------------------------------------------------------
// Cost matrices and nearest neighbours (coupling/cost.cpp)
// ------------------------------------------------------------------------------------------

// Squared Euclidean distances of rows of x to all rows of y (paper Eq. 14), y given transposed
// so the j loop is contiguous; no [k, k', d] temporary:
//   cost[i, j] = sum_t (x[i, t] - yt[t, j])^2
//   x [rows, d], yt [d, cols], cost [rows, cols]
void sqeuclidean_rows(const float* x, const float* yt, int64_t rows, int64_t cols, int64_t d,
                      float* cost) {
  for (int64_t i = 0; i < rows; ++i) {
    const float* xi = x + i * d;
    float* ci = cost + i * cols;
    int64_t j = 0;
    for (; j + 4 * kVecWidth <= cols; j += 4 * kVecWidth) {
      vf a0 = vzero(), a1 = vzero(), a2 = vzero(), a3 = vzero();
      for (int64_t t = 0; t < d; ++t) {
        const vf xt = vset1(xi[t]);
        const float* y = yt + t * cols + j;
        const vf d0 = vsub(xt, vload(y)), d1 = vsub(xt, vload(y + kVecWidth));
        const vf d2 = vsub(xt, vload(y + 2 * kVecWidth)), d3 = vsub(xt, vload(y + 3 * kVecWidth));
        a0 = vfmadd(d0, d0, a0);
        a1 = vfmadd(d1, d1, a1);
        a2 = vfmadd(d2, d2, a2);
        a3 = vfmadd(d3, d3, a3);
      }
      vstore(ci + j, a0);
      vstore(ci + j + kVecWidth, a1);
      vstore(ci + j + 2 * kVecWidth, a2);
      vstore(ci + j + 3 * kVecWidth, a3);
    }
    for (; j + kVecWidth <= cols; j += kVecWidth) {
      vf a = vzero();
      for (int64_t t = 0; t < d; ++t) {
        const vf dt = vsub(vset1(xi[t]), vload(yt + t * cols + j));
        a = vfmadd(dt, dt, a);
      }
      vstore(ci + j, a);
    }
    for (; j < cols; ++j) {
      float a = 0.0f;
      for (int64_t t = 0; t < d; ++t) {
        const float dt = xi[t] - yt[t * cols + j];
        a = dt * dt + a;
      }
      ci[j] = a;
    }
  }
}

// Dot products of rows of x with all rows of y (y transposed), for the cosine cost:
//   cost[i, j] = 1 - sum_t x[i, t] * yt[t, j]     (x and y rows already unit length)
//   x [rows, d], yt [d, cols], cost [rows, cols]
void one_minus_dot_rows(const float* x, const float* yt, int64_t rows, int64_t cols, int64_t d,
                        float* cost) {
  const vf one = vset1(1.0f);
  for (int64_t i = 0; i < rows; ++i) {
    const float* xi = x + i * d;
    float* ci = cost + i * cols;
    int64_t j = 0;
    for (; j + 4 * kVecWidth <= cols; j += 4 * kVecWidth) {
      vf a0 = vzero(), a1 = vzero(), a2 = vzero(), a3 = vzero();
      for (int64_t t = 0; t < d; ++t) {
        const vf xt = vset1(xi[t]);
        const float* y = yt + t * cols + j;
        a0 = vfmadd(xt, vload(y), a0);
        a1 = vfmadd(xt, vload(y + kVecWidth), a1);
        a2 = vfmadd(xt, vload(y + 2 * kVecWidth), a2);
        a3 = vfmadd(xt, vload(y + 3 * kVecWidth), a3);
      }
      vstore(ci + j, vsub(one, a0));
      vstore(ci + j + kVecWidth, vsub(one, a1));
      vstore(ci + j + 2 * kVecWidth, vsub(one, a2));
      vstore(ci + j + 3 * kVecWidth, vsub(one, a3));
    }
    for (; j + kVecWidth <= cols; j += kVecWidth) {
      vf a = vzero();
      for (int64_t t = 0; t < d; ++t) a = vfmadd(vset1(xi[t]), vload(yt + t * cols + j), a);
      vstore(ci + j, vsub(one, a));
    }
    for (; j < cols; ++j) {
      float a = 0.0f;
      for (int64_t t = 0; t < d; ++t) a = xi[t] * yt[t * cols + j] + a;
      ci[j] = 1.0f - a;
    }
  }
}

// Nearest neighbour per row: index[i] = argmin_j cost[i, j], ties to the lowest j. Lane-wise
// running minimum with the index blended arithmetically (idx += lt * (j - idx), lt in {0, 1});
// indices are exact in float below 2^24 (the caller checks cols).
//   cost [rows, cols], index [rows]
void argmin_rows(const float* cost, int64_t rows, int64_t cols, int32_t* index) {
  const vf vstep = vset1(static_cast<float>(kVecWidth));
  float iota[kVecWidth];
  for (int k = 0; k < kVecWidth; ++k) iota[k] = static_cast<float>(k);
  for (int64_t i = 0; i < rows; ++i) {
    const float* ci = cost + i * cols;
    float best_v = __builtin_inff();
    int64_t best_i = 0;
    int64_t j = 0;
    if (cols >= kVecWidth) {
      vf best = vload(ci), best_idx = vload(iota), idx = vadd(best_idx, vstep);
      for (j = kVecWidth; j + kVecWidth <= cols; j += kVecWidth) {
        const vf c = vload(ci + j);
        const vf lt = vgt_mask(best, c);  // 1 where c < best
        best_idx = vfmadd(lt, vsub(idx, best_idx), best_idx);
        best = vmin(best, c);
        idx = vadd(idx, vstep);
      }
      float bv[kVecWidth], bi[kVecWidth];
      vstore(bv, best);
      vstore(bi, best_idx);
      best_v = bv[0];
      best_i = static_cast<int64_t>(bi[0]);
      for (int k = 1; k < kVecWidth; ++k) {
        const int64_t lane_i = static_cast<int64_t>(bi[k]);
        if (bv[k] < best_v || (bv[k] == best_v && lane_i < best_i)) best_v = bv[k], best_i = lane_i;
      }
    }
    for (; j < cols; ++j)
      if (ci[j] < best_v) best_v = ci[j], best_i = j;
    index[i] = static_cast<int32_t>(best_i);
  }
}

}  // namespace mf::MF_ISA_NS

// The coupling module's SIMD kernels (bodies in coupling/isa_kernels.cpp, compiled once per ISA
// level), called through these entry points, which dispatch on mf::active_isa(). Pure functions
// over raw row-major pointers: no validation, no threads, no allocation. Callers (lsap.cpp,
// cost.cpp) check arguments and split rows across threads; tests call these directly to compare
// every ISA level with the scalar one.
#pragma once
#include <cstdint>

namespace mf::kernels {

// --- assignment solver (double precision; bit-identical at every ISA level) ---

// One shortest-path step: r_j = (base + c_j) - v_j; if r_j < spc_j: spc_j = r_j, path_j = row;
// then the smallest spc over all columns and over free ones (spc_j + free_penalty_j), ties to
// the lowest index. Visited columns: v_j = -inf, spc_j = +inf.
//   cost_row [m], v [m], free_penalty [m] (0 free / +inf assigned), spc [m], path [m] (row ids)
void lsap_relax(const float* cost_row, const double* v, const double* free_penalty, double* spc,
                double* path, int64_t m, double base, double row, int64_t* col_all, double* min_all,
                int64_t* col_free, double* min_free);
// The two smallest h_j = c_j - v_j of a row, in (value, index) order; j2 = -1 when m == 1.
void lsap_row_two_min(const float* cost_row, const double* v, int64_t m, double* min1, int64_t* j1,
                      double* min2, int64_t* j2);
// if c_j < col_min_j: col_min_j = c_j, col_argmin_j = row.
void lsap_column_min_update(const float* cost_row, int64_t m, double row, double* col_min,
                            double* col_argmin);
// Index of the first NaN/Inf in x[count], or -1.
int64_t first_nonfinite(const float* x, int64_t count);

// --- cost matrices and nearest neighbours (float) ---

// cost[i, j] = sum_t (x[i, t] - yt[t, j])^2;  x [rows, d], yt [d, cols], cost [rows, cols]
void sqeuclidean_rows(const float* x, const float* yt, int64_t rows, int64_t cols, int64_t d,
                      float* cost);
// cost[i, j] = 1 - sum_t x[i, t] yt[t, j];  x [rows, d], yt [d, cols], cost [rows, cols]
void one_minus_dot_rows(const float* x, const float* yt, int64_t rows, int64_t cols, int64_t d,
                        float* cost);
// index[i] = argmin_j cost[i, j] (lowest j on ties); cost [rows, cols], cols < 2^24
void argmin_rows(const float* cost, int64_t rows, int64_t cols, int32_t* index);

}  // namespace mf::kernels

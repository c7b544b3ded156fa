// Exact linear sum assignment (the "Hungarian" problem) for dense float cost matrices:
//   minimise sum_i cost[i, col(i)] over injective col: rows -> columns.
//
// Algorithm: successive shortest augmenting paths with dual potentials (Jonker & Volgenant 1987;
// the formulation of Crouse 2016, "On implementing 2D rectangular assignment algorithms", which
// scipy's linear_sum_assignment also uses), O(n^2 m) worst case, all arithmetic in double.
//   - square (n == m): a Jonker–Volgenant warm start first — column reduction, reduction
//     transfer and two rounds of augmenting row reduction — assigns most rows cheaply; the
//     shortest-path phase then augments the rows left free;
//   - rectangular n < m: row reduction (u_i = min_j cost[i, j], v = 0) warm start, then
//     shortest paths; every row is assigned, m - n columns stay free;
//   - n > m: solved as the transposed problem; every column is assigned and n - m rows get -1.
// The shortest-path step relaxes all columns of the visited row in one SIMD pass
// (coupling/isa_kernels.cpp, lsap_relax); visited columns are masked, not compacted.
//
// Ties are broken deterministically and identically at every ISA level and thread count:
// among equal tentative distances the search takes a free (unassigned) column first, then the
// lowest column index; warm-start minima take the lowest index. The solver is single-threaded.
//
// Certificate returned with the solution (tests check it on every random instance): potentials
// u [n], v [m] with, up to rounding,
//   cost[i, j] - u_i - v_j >= 0 for all i, j     (dual feasibility)
//   cost[i, j] - u_i - v_j == 0 on assigned pairs (complementary slackness)
//   n < m: v_j <= 0, and v_j == 0 on every unassigned column
//   n > m: u_i <= 0, and u_i == 0 on every unassigned row
// so sum(u) + sum(v) equals the total cost, which proves optimality.
//
// Errors: an empty matrix, a NaN or +-Inf entry (named by row and column), or a size above
// 2^31 - 1 throw std::invalid_argument.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace mf {

struct LsapOptions {
  // Jonker–Volgenant warm start for square matrices. Off: the row reduction, then shortest
  // paths for every row left free (close to scipy's / Crouse's algorithm). Both are exact.
  bool warm_start = true;
};

struct LsapResult {
  std::vector<int32_t> col_for_row;  // [n] column of row i; -1 only for the n - m free rows when n > m
  std::vector<int32_t> row_for_col;  // [m] row of column j; -1 for the m - n free columns when n < m
  double total_cost = 0;             // sum over assigned rows of cost[i, col_for_row[i]] (double)
  std::vector<double> u;             // [n] row potentials
  std::vector<double> v;             // [m] column potentials
  // Work counters (for benchmarks): row scans of the warm start, shortest-path steps (one
  // visited row each) and augmentations.
  int64_t warm_start_scans = 0, path_steps = 0, augmentations = 0;
};

// cost [n, m] row-major contiguous.
LsapResult linear_sum_assignment(const float* cost, int64_t n, int64_t m, const LsapOptions& options = {});
// cost: a 2-D float tensor (any strides).
LsapResult linear_sum_assignment(const Tensor& cost, const LsapOptions& options = {});

// The optimality certificate of a result, measured (tests and benchmarks validate with it).
// Errors are absolute; ok(tol) accepts them up to tol * scale, scale = max(1, max |cost|).
struct LsapCertificate {
  bool valid_assignment = false;  // injective, consistent maps, min(n, m) pairs, costs summed
  std::string problem;            // the first structural problem found, if any
  double scale = 1;               // max(1, max |cost|)
  double total_error = 0;         // |total_cost - sum of assigned costs|
  double dual_infeasibility = 0;  // max(0, -min_ij (cost_ij - u_i - v_j))
  double slackness_error = 0;     // max over assigned pairs |cost_ij - u_i - v_j|
  double free_potential_error = 0;  // max |v_j| on free columns (n < m), |u_i| on free rows (n > m),
                                    // and max(0, v_j) resp. max(0, u_i) everywhere then
  double duality_gap = 0;         // |sum u + sum v - total_cost| (accepted up to tol * scale * (n + m))
  int64_t terms = 0;              // n + m
  bool ok(double tol) const;
};
LsapCertificate check_lsap_certificate(const float* cost, int64_t n, int64_t m, const LsapResult& result);

// Reference: minimum total cost by enumerating all injective maps rows -> columns (n <= m <= 10;
// n > m is enumerated on the transpose); the assignment found goes to col_for_row [n] when non-null.
double linear_sum_assignment_brute_force(const float* cost, int64_t n, int64_t m,
                                         std::vector<int32_t>* col_for_row = nullptr);

}  // namespace mf

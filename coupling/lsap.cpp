// Linear sum assignment: warm starts, shortest augmenting paths, the transposed case and the
// brute-force reference (see lsap.h for the algorithm, the tie rule and the certificate).
#include "coupling/lsap.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "coupling/kernels.h"

namespace mf {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The solver's state for an [n, m] problem with n <= m. Row-major float costs are read in place.
struct LsapState {
  const float* cost;  // [n, m]
  int64_t n, m;
  std::vector<double> u;             // [n] row potentials
  std::vector<double> v;             // [m] column potentials
  std::vector<int32_t> col4row;      // [n] -1 = free row
  std::vector<int32_t> row4col;      // [m] -1 = free column
  std::vector<int64_t> free_rows;    // rows left for the shortest-path phase, in order
  int64_t warm_start_scans = 0, path_steps = 0, augmentations = 0;

  LsapState(const float* c, int64_t rows, int64_t cols)
      : cost(c), n(rows), m(cols), u(rows, 0.0), v(cols, 0.0), col4row(rows, -1), row4col(cols, -1) {}
  const float* row(int64_t i) const { return cost + i * m; }
};

// Row reduction (any n <= m): v = 0, u_i = min_j c_ij; row i takes its first minimal column
// (or the second if tied and free) unless an earlier row took it.
void row_reduction_start(LsapState& s) {
  for (int64_t i = 0; i < s.n; ++i) {
    double min1, min2;
    int64_t j1, j2;
    kernels::lsap_row_two_min(s.row(i), s.v.data(), s.m, &min1, &j1, &min2, &j2);
    ++s.warm_start_scans;
    s.u[i] = min1;
    int64_t j = j1;
    if (s.row4col[j] >= 0 && j2 >= 0 && min2 == min1 && s.row4col[j2] < 0) j = j2;
    if (s.row4col[j] < 0) {
      s.row4col[j] = static_cast<int32_t>(i);
      s.col4row[i] = static_cast<int32_t>(j);
    } else {
      s.free_rows.push_back(i);
    }
  }
}

// Jonker–Volgenant warm start (square only). Invariant kept throughout: every assigned row's
// column attains min_j (c_ij - v_j), so u_i = that minimum gives a feasible dual with zero
// reduced cost on the assigned pairs.
void jonker_volgenant_start(LsapState& s) {
  const int64_t n = s.n;
  // Column reduction: v_j = min_i c_ij (first row on ties); columns from the last to the first
  // are given to their minimal row, a row keeping the cheapest of the columns it wins.
  std::vector<double> col_min(n, kInf), col_argmin(n, 0.0);
  for (int64_t i = 0; i < n; ++i)
    kernels::lsap_column_min_update(s.row(i), n, static_cast<double>(i), col_min.data(), col_argmin.data());
  s.warm_start_scans += n;
  std::vector<int32_t> matches(n, 0);
  for (int64_t j = n - 1; j >= 0; --j) {
    const int64_t i = static_cast<int64_t>(col_argmin[j]);
    s.v[j] = col_min[j];
    if (++matches[i] == 1) {
      s.col4row[i] = static_cast<int32_t>(j);
      s.row4col[j] = static_cast<int32_t>(i);
    } else if (s.v[j] < s.v[s.col4row[i]]) {
      s.row4col[s.col4row[i]] = -1;
      s.col4row[i] = static_cast<int32_t>(j);
      s.row4col[j] = static_cast<int32_t>(i);
    }
  }
  // Reduction transfer: a row that won exactly one column j1 moves its slack onto v_j1:
  //   v_j1 = c_{i,j1} - min_{j != j1} (c_ij - v_j)
  std::vector<int64_t> free_rows;
  for (int64_t i = 0; i < n; ++i) {
    if (matches[i] == 0) {
      free_rows.push_back(i);
    } else if (matches[i] == 1 && n > 1) {
      const int64_t j1 = s.col4row[i];
      double min1, min2;
      int64_t k1, k2;
      kernels::lsap_row_two_min(s.row(i), s.v.data(), n, &min1, &k1, &min2, &k2);
      ++s.warm_start_scans;
      const double others = (k1 == j1) ? min2 : min1;
      s.v[j1] = static_cast<double>(s.row(i)[j1]) - others;
    }
  }
  // Augmenting row reduction, two rounds: a free row i takes its best column j1 and lowers v_j1
  // until the second best ties, c_{i,j1} - v_j1 = min2; the evicted row continues at once (when
  // v moved) or waits for the next round. Bounded (floating-point ties can make chains long);
  // rows left over go to the shortest-path phase, which needs nothing of this phase but the
  // invariant.
  int64_t budget = 4 * n + 64;
  for (int round = 0; round < 2 && !free_rows.empty(); ++round) {
    const int64_t count = static_cast<int64_t>(free_rows.size());
    int64_t k = 0, kept = 0;
    while (k < count) {
      const int64_t i = free_rows[k++];
      double umin, usub;
      int64_t j1, j2;
      kernels::lsap_row_two_min(s.row(i), s.v.data(), n, &umin, &j1, &usub, &j2);
      ++s.warm_start_scans;
      --budget;
      int64_t i0 = s.row4col[j1];
      const bool lowered = umin < usub;
      if (lowered) {
        s.v[j1] -= usub - umin;
      } else if (i0 >= 0) {  // tie: take the second column, which may be free
        j1 = j2;
        i0 = s.row4col[j2];
      }
      s.col4row[i] = static_cast<int32_t>(j1);
      s.row4col[j1] = static_cast<int32_t>(i);
      if (i0 >= 0) {
        s.col4row[i0] = -1;
        if (lowered && budget > 0) free_rows[--k] = i0;  // continue the chain with i0
        else free_rows[kept++] = i0;                     // slot kept-1 < k was already read
      }
    }
    free_rows.resize(kept);
  }
  // Explicit row potentials.
  for (int64_t i = 0; i < n; ++i) {
    double min1, min2;
    int64_t j1, j2;
    kernels::lsap_row_two_min(s.row(i), s.v.data(), n, &min1, &j1, &min2, &j2);
    s.u[i] = min1;
  }
  s.warm_start_scans += n;
  s.free_rows = std::move(free_rows);
}

// Shortest augmenting paths for every free row (Crouse 2016, Alg. 4, all columns per step).
void augment_free_rows(LsapState& s) {
  const int64_t n = s.n, m = s.m;
  std::vector<double> spc(m), path(m, -1.0), free_penalty(m);  // [m] each
  std::vector<int64_t> visited_rows(n), visited_cols(m);       // SR, SC in visiting order
  std::vector<double> visited_spc(m), visited_v(m);            // spc and v of SC when visited
  for (int64_t j = 0; j < m; ++j) free_penalty[j] = s.row4col[j] < 0 ? 0.0 : kInf;

  for (const int64_t cur : s.free_rows) {
    std::fill(spc.begin(), spc.end(), kInf);
    int64_t i = cur, sink = -1, nsr = 0, nsc = 0;
    double min_val = 0.0;
    while (sink < 0) {
      visited_rows[nsr++] = i;
      int64_t col_all, col_free;
      double min_all, min_free;
      kernels::lsap_relax(s.row(i), s.v.data(), free_penalty.data(), spc.data(), path.data(), m,
                          min_val - s.u[i], static_cast<double>(i), &col_all, &min_all, &col_free,
                          &min_free);
      ++s.path_steps;
      int64_t j;
      if (min_free <= min_all) {  // a free column is among the closest: the path ends there
        j = col_free;
        min_val = min_free;
        sink = j;
      } else {
        j = col_all;
        min_val = min_all;
        i = s.row4col[j];
      }
      visited_cols[nsc] = j;
      visited_spc[nsc] = min_val;
      visited_v[nsc] = s.v[j];
      ++nsc;
      s.v[j] = -kInf;  // masks column j out of later relaxations
      spc[j] = kInf;
    }
    // Potentials: u_cur += d, u_i += d - spc(col of i) for the other visited rows,
    // v_j -= d - spc_j for the visited columns (d = min_val, the sink's distance).
    s.u[cur] += min_val;
    for (int64_t k = 1; k < nsr; ++k) s.u[visited_rows[k]] += min_val - visited_spc[k - 1];
    for (int64_t k = 0; k < nsc; ++k) s.v[visited_cols[k]] = visited_v[k] - (min_val - visited_spc[k]);
    // Flip the alternating path back from the sink.
    free_penalty[sink] = kInf;
    int64_t j = sink;
    for (;;) {
      const int64_t r = static_cast<int64_t>(path[j]);
      s.row4col[j] = static_cast<int32_t>(r);
      const int64_t next = s.col4row[r];
      s.col4row[r] = static_cast<int32_t>(j);
      j = next;
      if (r == cur) break;
    }
    ++s.augmentations;
  }
}

void check_finite(const float* cost, int64_t n, int64_t m, const char* who) {
  const int64_t bad = kernels::first_nonfinite(cost, n * m);
  if (bad < 0) return;
  const float x = cost[bad];
  const char* what = std::isnan(x) ? "NaN" : (x > 0 ? "+Inf" : "-Inf");
  throw std::invalid_argument(std::string(who) + ": cost[" + std::to_string(bad / m) + ", " +
                              std::to_string(bad % m) + "] (row " + std::to_string(bad / m) +
                              ", column " + std::to_string(bad % m) + ") is " + what +
                              "; every cost must be finite");
}

void check_sizes(int64_t n, int64_t m, const char* who) {
  if (n <= 0 || m <= 0)
    throw std::invalid_argument(std::string(who) + ": expected a non-empty cost matrix, got [" +
                                std::to_string(n) + ", " + std::to_string(m) + "]");
  if (n > std::numeric_limits<int32_t>::max() || m > std::numeric_limits<int32_t>::max())
    throw std::invalid_argument(std::string(who) + ": matrix [" + std::to_string(n) + ", " +
                                std::to_string(m) + "] exceeds 2^31 - 1 rows or columns");
}

// Solves an [n, m] problem with n <= m.
LsapResult solve_wide(const float* cost, int64_t n, int64_t m, const LsapOptions& options) {
  LsapState s(cost, n, m);
  if (options.warm_start && n == m) jonker_volgenant_start(s);
  else row_reduction_start(s);
  augment_free_rows(s);
  LsapResult r;
  r.total_cost = 0.0;
  for (int64_t i = 0; i < n; ++i) r.total_cost += static_cast<double>(s.row(i)[s.col4row[i]]);
  r.col_for_row = std::move(s.col4row);
  r.row_for_col = std::move(s.row4col);
  r.u = std::move(s.u);
  r.v = std::move(s.v);
  r.warm_start_scans = s.warm_start_scans;
  r.path_steps = s.path_steps;
  r.augmentations = s.augmentations;
  return r;
}

}  // namespace

LsapResult linear_sum_assignment(const float* cost, int64_t n, int64_t m, const LsapOptions& options) {
  constexpr const char* who = "linear_sum_assignment";
  check_sizes(n, m, who);
  check_finite(cost, n, m, who);
  if (n <= m) return solve_wide(cost, n, m, options);
  // Tall: solve the transpose [m, n] and swap the roles of rows and columns back.
  std::vector<float> transposed(static_cast<size_t>(n * m));  // [m, n]
  constexpr int64_t kTile = 32;
  for (int64_t i0 = 0; i0 < n; i0 += kTile)
    for (int64_t j0 = 0; j0 < m; j0 += kTile)
      for (int64_t i = i0; i < std::min(n, i0 + kTile); ++i)
        for (int64_t j = j0; j < std::min(m, j0 + kTile); ++j) transposed[j * n + i] = cost[i * m + j];
  LsapResult t = solve_wide(transposed.data(), m, n, options);
  LsapResult r;
  r.col_for_row = std::move(t.row_for_col);
  r.row_for_col = std::move(t.col_for_row);
  r.u = std::move(t.v);
  r.v = std::move(t.u);
  r.total_cost = 0.0;  // in row order of the original matrix
  for (int64_t i = 0; i < n; ++i)
    if (r.col_for_row[i] >= 0) r.total_cost += static_cast<double>(cost[i * m + r.col_for_row[i]]);
  r.warm_start_scans = t.warm_start_scans;
  r.path_steps = t.path_steps;
  r.augmentations = t.augmentations;
  return r;
}

LsapResult linear_sum_assignment(const Tensor& cost, const LsapOptions& options) {
  if (!cost.defined() || cost.ndim() != 2)
    throw ShapeError("linear_sum_assignment: expected a 2-D cost tensor [n, m], got " +
                     (cost.defined() ? cost.shape().str() : std::string("an undefined tensor")));
  Tensor c = cost.contiguous();
  return linear_sum_assignment(c.data(), c.size(0), c.size(1), options);
}

bool LsapCertificate::ok(double tol) const {
  const double t = tol * scale;
  return valid_assignment && total_error <= t && dual_infeasibility <= t && slackness_error <= t &&
         free_potential_error <= t && duality_gap <= t * static_cast<double>(terms);
}

LsapCertificate check_lsap_certificate(const float* cost, int64_t n, int64_t m, const LsapResult& r) {
  LsapCertificate c;
  c.terms = n + m;
  const auto fail = [&](const std::string& what) {
    if (c.problem.empty()) c.problem = what;
  };
  if (static_cast<int64_t>(r.col_for_row.size()) != n || static_cast<int64_t>(r.row_for_col.size()) != m ||
      static_cast<int64_t>(r.u.size()) != n || static_cast<int64_t>(r.v.size()) != m) {
    fail("result sizes do not match [" + std::to_string(n) + ", " + std::to_string(m) + "]");
    return c;
  }
  for (int64_t e = 0; e < n * m; ++e) c.scale = std::max(c.scale, std::fabs(static_cast<double>(cost[e])));
  int64_t pairs = 0;
  double sum = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    const int32_t j = r.col_for_row[i];
    if (j < 0) continue;
    if (j >= m || r.row_for_col[j] != i) fail("row " + std::to_string(i) + " and its column disagree");
    else {
      ++pairs;
      sum += cost[i * m + j];
      c.slackness_error = std::max(c.slackness_error, std::fabs(static_cast<double>(cost[i * m + j]) - r.u[i] - r.v[j]));
    }
  }
  for (int64_t j = 0; j < m; ++j) {
    const int32_t i = r.row_for_col[j];
    if (i >= n || (i >= 0 && r.col_for_row[i] != j)) fail("column " + std::to_string(j) + " and its row disagree");
  }
  if (pairs != std::min(n, m)) fail(std::to_string(pairs) + " pairs assigned, expected " + std::to_string(std::min(n, m)));
  c.valid_assignment = c.problem.empty();
  c.total_error = std::fabs(sum - r.total_cost);
  double min_reduced = kInf, dual = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    dual += r.u[i];
    for (int64_t j = 0; j < m; ++j) min_reduced = std::min(min_reduced, static_cast<double>(cost[i * m + j]) - r.u[i] - r.v[j]);
  }
  for (int64_t j = 0; j < m; ++j) dual += r.v[j];
  c.dual_infeasibility = std::max(0.0, -min_reduced);
  if (n < m)
    for (int64_t j = 0; j < m; ++j)
      c.free_potential_error = std::max(c.free_potential_error, r.row_for_col[j] < 0 ? std::fabs(r.v[j]) : std::max(0.0, r.v[j]));
  if (n > m)
    for (int64_t i = 0; i < n; ++i)
      c.free_potential_error = std::max(c.free_potential_error, r.col_for_row[i] < 0 ? std::fabs(r.u[i]) : std::max(0.0, r.u[i]));
  c.duality_gap = std::fabs(dual - r.total_cost);
  return c;
}

namespace {
// Depth-first enumeration of injective maps, partial sums in row order.
void brute_force_dfs(const float* cost, int64_t n, int64_t m, bool transposed, int64_t row, double partial,
                     std::vector<char>& used, std::vector<int32_t>& current, double& best,
                     std::vector<int32_t>& best_map) {
  if (row == n) {
    if (partial < best) {
      best = partial;
      best_map = current;
    }
    return;
  }
  for (int64_t j = 0; j < m; ++j) {
    if (used[j]) continue;
    used[j] = 1;
    current[row] = static_cast<int32_t>(j);
    const float c = transposed ? cost[j * n + row] : cost[row * m + j];
    brute_force_dfs(cost, n, m, transposed, row + 1, partial + static_cast<double>(c), used, current,
                    best, best_map);
    used[j] = 0;
  }
}
}  // namespace

double linear_sum_assignment_brute_force(const float* cost, int64_t n, int64_t m,
                                         std::vector<int32_t>* col_for_row) {
  constexpr const char* who = "linear_sum_assignment_brute_force";
  check_sizes(n, m, who);
  if (std::max(n, m) > 10)
    throw std::invalid_argument(std::string(who) + ": at most 10 rows and columns, got [" +
                                std::to_string(n) + ", " + std::to_string(m) + "]");
  const bool transposed = n > m;  // enumerate maps from the smaller side
  const int64_t rows = transposed ? m : n, cols = transposed ? n : m;
  std::vector<char> used(cols, 0);
  std::vector<int32_t> current(rows, -1), best_map(rows, -1);
  double best = kInf;
  brute_force_dfs(cost, rows, cols, transposed, 0, 0.0, used, current, best, best_map);
  if (col_for_row) {
    col_for_row->assign(n, -1);
    for (int64_t r = 0; r < rows; ++r) {
      if (transposed) (*col_for_row)[best_map[r]] = static_cast<int32_t>(r);
      else (*col_for_row)[r] = best_map[r];
    }
  }
  return best;
}

}  // namespace mf

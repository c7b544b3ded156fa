// Cost matrices and the row-wise argmin: argument checks, layout (y transposed once), row
// blocks across OpenMP threads, and the naive double references.
#include "coupling/cost.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "core/parallel.h"
#include "coupling/kernels.h"

namespace mf {
namespace {

constexpr int64_t kRowBlock = 16;  // rows per task

void check_cost_args(const char* who, const float* x, int64_t k, const float* y, int64_t kt, int64_t d,
                     const void* cost) {
  if (k < 0 || kt < 0 || d < 1)
    throw std::invalid_argument(std::string(who) + ": expected k >= 0, k' >= 0 and d >= 1, got k = " +
                                std::to_string(k) + ", k' = " + std::to_string(kt) + ", d = " +
                                std::to_string(d));
  if ((k > 0 && (!x || !cost)) || (kt > 0 && !y))
    throw std::invalid_argument(std::string(who) + ": null feature or cost pointer");
}

// yt [d, kt] = y^T, each row of y scaled by scale[j] (nullptr: 1).
std::vector<float> transpose_features(const float* y, int64_t kt, int64_t d, const float* scale) {
  std::vector<float> yt(static_cast<size_t>(kt * d));
  for (int64_t j = 0; j < kt; ++j) {
    const float s = scale ? scale[j] : 1.0f;
    for (int64_t t = 0; t < d; ++t) yt[t * kt + j] = y[j * d + t] * s;
  }
  return yt;
}

// 1 / |row| for each row of x [k, d] (0 for a zero row), the norm taken in double.
std::vector<float> inverse_row_norms(const float* x, int64_t k, int64_t d) {
  std::vector<float> inv(static_cast<size_t>(k));
  for (int64_t i = 0; i < k; ++i) {
    double s = 0.0;
    for (int64_t t = 0; t < d; ++t) s += static_cast<double>(x[i * d + t]) * x[i * d + t];
    inv[i] = s > 0.0 ? static_cast<float>(1.0 / std::sqrt(s)) : 0.0f;
  }
  return inv;
}

}  // namespace

CostMetric parse_cost_metric(const std::string& name) {
  if (name == "sqeuclidean") return CostMetric::SquaredEuclidean;
  if (name == "cosine") return CostMetric::Cosine;
  throw std::invalid_argument("unknown cost metric '" + name + "' (expected sqeuclidean or cosine)");
}

const char* cost_metric_name(CostMetric metric) {
  return metric == CostMetric::Cosine ? "cosine" : "sqeuclidean";
}

void sqeuclidean_cost(const float* x, int64_t k, const float* y, int64_t kt, int64_t d, float* cost) {
  check_cost_args("sqeuclidean_cost", x, k, y, kt, d, cost);
  if (k == 0 || kt == 0) return;
  const std::vector<float> yt = transpose_features(y, kt, d, nullptr);  // [d, kt]
  const int64_t blocks = (k + kRowBlock - 1) / kRowBlock;
#pragma omp parallel for schedule(static) if (worth_parallel(k * kt * d))
  for (int64_t b = 0; b < blocks; ++b) {
    const int64_t i0 = b * kRowBlock, rows = std::min(kRowBlock, k - i0);
    kernels::sqeuclidean_rows(x + i0 * d, yt.data(), rows, kt, d, cost + i0 * kt);
  }
}

void cosine_cost(const float* x, int64_t k, const float* y, int64_t kt, int64_t d, float* cost) {
  check_cost_args("cosine_cost", x, k, y, kt, d, cost);
  if (k == 0 || kt == 0) return;
  const std::vector<float> inv_x = inverse_row_norms(x, k, d), inv_y = inverse_row_norms(y, kt, d);
  std::vector<float> xn(static_cast<size_t>(k * d));  // [k, d] unit rows
  for (int64_t i = 0; i < k; ++i)
    for (int64_t t = 0; t < d; ++t) xn[i * d + t] = x[i * d + t] * inv_x[i];
  const std::vector<float> ynt = transpose_features(y, kt, d, inv_y.data());  // [d, kt] unit columns
  const int64_t blocks = (k + kRowBlock - 1) / kRowBlock;
#pragma omp parallel for schedule(static) if (worth_parallel(k * kt * d))
  for (int64_t b = 0; b < blocks; ++b) {
    const int64_t i0 = b * kRowBlock, rows = std::min(kRowBlock, k - i0);
    float* c = cost + i0 * kt;
    kernels::one_minus_dot_rows(xn.data() + i0 * d, ynt.data(), rows, kt, d, c);
    for (int64_t e = 0; e < rows * kt; ++e) c[e] = std::min(2.0f, std::max(0.0f, c[e]));
  }
}

void pairwise_cost(CostMetric metric, const float* x, int64_t k, const float* y, int64_t kt, int64_t d,
                   float* cost) {
  if (metric == CostMetric::Cosine) cosine_cost(x, k, y, kt, d, cost);
  else sqeuclidean_cost(x, k, y, kt, d, cost);
}

Tensor pairwise_cost(const Tensor& x_in, const Tensor& y_in, CostMetric metric) {
  if (!x_in.defined() || !y_in.defined() || x_in.ndim() != 2 || y_in.ndim() != 2 ||
      x_in.size(1) != y_in.size(1) || x_in.size(1) < 1)
    throw_shape_error("pairwise_cost", "expected features [k, d] and [k', d] with d >= 1",
                      x_in.defined() ? x_in.shape() : Shape{}, y_in.defined() ? y_in.shape() : Shape{});
  const Tensor x = x_in.contiguous(), y = y_in.contiguous();
  Tensor cost = Tensor::empty({x.size(0), y.size(0)});
  pairwise_cost(metric, x.data(), x.size(0), y.data(), y.size(0), x.size(1), cost.data());
  return cost;
}

void rowwise_argmin(const float* cost, int64_t rows, int64_t cols, int32_t* index) {
  if (rows < 0 || cols < 1 || cols > INT32_MAX)
    throw std::invalid_argument("rowwise_argmin: expected rows >= 0 and 1 <= cols < 2^31, got rows = " +
                                std::to_string(rows) + ", cols = " + std::to_string(cols));
  if (rows == 0) return;
  if (cols >= (int64_t{1} << 24)) {  // float lane indices would not be exact
    rowwise_argmin_reference(cost, rows, cols, index);
    return;
  }
  const int64_t blocks = (rows + kRowBlock - 1) / kRowBlock;
#pragma omp parallel for schedule(static) if (worth_parallel(rows * cols))
  for (int64_t b = 0; b < blocks; ++b) {
    const int64_t i0 = b * kRowBlock;
    kernels::argmin_rows(cost + i0 * cols, std::min(kRowBlock, rows - i0), cols, index + i0);
  }
}

void pairwise_cost_reference(CostMetric metric, const float* x, int64_t k, const float* y, int64_t kt,
                             int64_t d, double* cost) {
  for (int64_t i = 0; i < k; ++i)
    for (int64_t j = 0; j < kt; ++j) {
      double sq = 0.0, dot = 0.0, nx = 0.0, ny = 0.0;
      for (int64_t t = 0; t < d; ++t) {
        const double a = x[i * d + t], b = y[j * d + t];
        sq += (a - b) * (a - b);
        dot += a * b;
        nx += a * a;
        ny += b * b;
      }
      double c = sq;
      if (metric == CostMetric::Cosine) {
        c = (nx > 0.0 && ny > 0.0) ? 1.0 - dot / (std::sqrt(nx) * std::sqrt(ny)) : 1.0;
        c = std::min(2.0, std::max(0.0, c));
      }
      cost[i * kt + j] = c;
    }
}

void rowwise_argmin_reference(const float* cost, int64_t rows, int64_t cols, int32_t* index) {
  for (int64_t i = 0; i < rows; ++i) {
    int64_t best = 0;
    for (int64_t j = 1; j < cols; ++j)
      if (cost[i * cols + j] < cost[i * cols + best]) best = j;
    index[i] = static_cast<int32_t>(best);
  }
}

}  // namespace mf

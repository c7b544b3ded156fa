// Cost matrices between two feature sets and the nearest-neighbour argmin (paper §3.3, Eq. 14).
// Row-major float arrays: x [k, d], y [k', d] -> cost [k, k']. SIMD (coupling/isa_kernels.cpp)
// and parallel over rows (bit-identical for any thread count); no [k, k', d] temporary — only
// a transposed copy of y ([d, k']) is made. Each fast function keeps a naive double-precision
// reference beside it for tests.
#pragma once
#include <cstdint>
#include <string>

#include "core/tensor.h"

namespace mf {

enum class CostMetric : int {
  SquaredEuclidean = 0,  // |x_i - y_j|^2 (Eq. 14)
  Cosine,                // 1 - <x_i, y_j> / (|x_i| |y_j|); a zero row counts as orthogonal (cost 1)
};
// "sqeuclidean" | "cosine"; throws std::invalid_argument naming the accepted values.
CostMetric parse_cost_metric(const std::string& name);
const char* cost_metric_name(CostMetric metric);

// cost[i, j] = sum_t (x[i, t] - y[j, t])^2;  x [k, d], y [kt, d], cost [k, kt]
void sqeuclidean_cost(const float* x, int64_t k, const float* y, int64_t kt, int64_t d, float* cost);
// cost[i, j] = 1 - <x_i, y_j> / (|x_i| |y_j|), clamped to [0, 2];  shapes as above
void cosine_cost(const float* x, int64_t k, const float* y, int64_t kt, int64_t d, float* cost);
void pairwise_cost(CostMetric metric, const float* x, int64_t k, const float* y, int64_t kt, int64_t d,
                   float* cost);
// Tensor form: x [k, d], y [k', d] -> [k, k'] (no autograd: the coupling is not differentiated).
Tensor pairwise_cost(const Tensor& x, const Tensor& y, CostMetric metric);

// index[i] = argmin_j cost[i, j], ties to the lowest j;  cost [rows, cols], index [rows].
// cost must hold no NaN (couple() checks its features; a NaN row gives an unspecified index).
void rowwise_argmin(const float* cost, int64_t rows, int64_t cols, int32_t* index);

// Naive references in double (the same formulas, one element at a time).
void pairwise_cost_reference(CostMetric metric, const float* x, int64_t k, const float* y, int64_t kt,
                             int64_t d, double* cost);
void rowwise_argmin_reference(const float* cost, int64_t rows, int64_t cols, int32_t* index);

}  // namespace mf

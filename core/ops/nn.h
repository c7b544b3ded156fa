// Neural-network ops with autograd: the softmax family, layer norm, dropout, row gathers
// (embedding, index_select0), concat / split / stack0, cross-entropy (hard and soft targets) and
// argmin over rows. Each op's forward, backward and tape glue sit together in one of
// core/ops/{softmax,layer_norm,dropout,index,shape_ops}.cpp; the kernels they call are in
// core/kernels/nn_kernels.h.
//
// Templates over T = float (Tensor: SIMD kernels picked by active_isa(), rows split over the
// OpenMP pool, bit-identical for any thread count) and T = double (TensorD: plain loops, for
// gradient checks); both are instantiated in the .cpp files. Inputs may be strided views
// (they are made contiguous first, which keeps their grad path). Shapes follow PyTorch.
// Misuse (shapes, indices, p) throws ShapeError / std::invalid_argument naming the op and
// what was found. Not here: elementwise math, reductions and matmul (other op headers).
#pragma once
#include <cstdint>
#include <vector>

#include "core/rng.h"
#include "core/tensor.h"

namespace mf {

// --- softmax family (over the last axis; saved for backward: the output) ---

// y = exp(x - max) / sum exp(x - max), per row of the last axis. x: [..., D], ndim >= 1.
template <class T>
BasicTensor<T> softmax(const BasicTensor<T>& x);
// y = x - logsumexp(x), per row of the last axis. x: [..., D], ndim >= 1.
template <class T>
BasicTensor<T> log_softmax(const BasicTensor<T>& x);

// --- layer norm (as torch.nn.functional.layer_norm over the last axis; biased variance) ---

// y = (x - mean) / sqrt(var + eps) * gamma + beta.  x: [..., D]; gamma, beta: [D] or undefined
// (BasicTensor<T>()), meaning 1 and 0. Saved for backward: x, gamma and mean, rstd per row.
template <class T>
BasicTensor<T> layer_norm(const BasicTensor<T>& x, const BasicTensor<T>& gamma, const BasicTensor<T>& beta,
                          double eps = 1e-5);

// --- dropout ---

// Inverted dropout: y_i = keep_i ? x_i / (1 - p) : 0 with keep_i = rng.uniform_at(counter_base + i) >= p
// (i the flat index of x), so the mask is the same for any thread count. Returns x itself when
// !training or p == 0. p in [0, 1] (1 drops everything). Saved for backward: the Rng and
// counter_base only (the mask is drawn again). The caller advances counter_base by x.numel()
// between calls to get fresh masks.
template <class T>
BasicTensor<T> dropout(const BasicTensor<T>& x, double p, const Rng& rng, uint64_t counter_base, bool training);

// --- row gathers (backward: deterministic scatter-add into the table's gradient) ---

// out[..., :] = weight[ids[...], :].  weight: [V, D], ids: any shape (ndim <= 5) -> [..., D].
// Ids outside [0, V) throw ShapeError naming the id, its position and V.
template <class T>
BasicTensor<T> embedding(const BasicTensor<T>& weight, const IndexTensor& ids);
// out[i, ...] = x[idx[i], ...].  x: [R, ...], idx: [n] -> [n, ...].
template <class T>
BasicTensor<T> index_select0(const BasicTensor<T>& x, const IndexTensor& idx);

// --- concat / split / stack ---

// Joins parts along `axis` (negative counts from the end); all other dims must agree.
template <class T>
BasicTensor<T> concat(const std::vector<BasicTensor<T>>& parts, int axis);
// Cuts x along `axis` into pieces of the given sizes (sum == x.size(axis)); every piece has its
// own grad path into x.
template <class T>
std::vector<BasicTensor<T>> split(const BasicTensor<T>& x, const std::vector<int64_t>& sizes, int axis);
// Stacks equal-shape parts along a new first axis: [n, ...shape].
template <class T>
BasicTensor<T> stack0(const std::vector<BasicTensor<T>>& parts);

// Overloads so that braced lists work: concat({a, b}, 1), stack0({a, b}).
inline BasicTensor<float> concat(const std::vector<BasicTensor<float>>& parts, int axis) { return concat<float>(parts, axis); }
inline BasicTensor<double> concat(const std::vector<BasicTensor<double>>& parts, int axis) { return concat<double>(parts, axis); }
inline BasicTensor<float> stack0(const std::vector<BasicTensor<float>>& parts) { return stack0<float>(parts); }
inline BasicTensor<double> stack0(const std::vector<BasicTensor<double>>& parts) { return stack0<double>(parts); }

// --- losses ---

// Mean over non-ignored rows of -log_softmax(logits)[i, targets[i]] (torch.nn.functional.cross_entropy,
// reduction 'mean', no class weights). logits: [N, C], targets: [N] with values in [0, C) or
// == ignore_index. All rows ignored gives NaN, as PyTorch (with a zero gradient). Returns a
// scalar (shape []). Saved for backward: logits and logsumexp per row.
template <class T>
BasicTensor<T> cross_entropy(const BasicTensor<T>& logits, const IndexTensor& targets, int32_t ignore_index = -100);
// Soft targets: mean over N of -sum_j target_probs[i, j] * log_softmax(logits)[i, j]
// (torch cross_entropy with probability targets). logits, target_probs: [N, C]; gradients flow
// to both (target_probs' is -log_softmax / N). Returns a scalar.
template <class T>
BasicTensor<T> cross_entropy_with_probs(const BasicTensor<T>& logits, const BasicTensor<T>& target_probs);

// --- argmin ---

// index[i] = argmin_j d[i, j] (no grad). d: [N, M] with M >= 1 -> [N]. Ties give the lowest j;
// NaN entries are never chosen.
template <class T>
IndexTensor argmin_rows(const BasicTensor<T>& d);

}  // namespace mf

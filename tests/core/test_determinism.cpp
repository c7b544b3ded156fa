// Thread-count determinism: every parallel op gives bit-identical outputs and gradients with 1
// and 2 OpenMP threads, on sizes above the worth_parallel() threshold so the parallel paths
// really run. Covers the NN ops (core/ops/nn.h) and, when their headers exist, the matrix and
// convolution ops of core/ops/linalg.h and core/ops/conv.h.
#include <doctest/doctest.h>

#include <cstring>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "core/kernels/nn_kernels.h"
#include "core/ops/nn.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "tests/support/check.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

#if __has_include("core/ops/linalg.h")
#include "core/ops/linalg.h"
#define MF_HAVE_LINALG_OPS 1
#endif
#if __has_include("core/ops/conv.h")
#include "core/ops/conv.h"
#define MF_HAVE_CONV_OPS 1
#endif
#if __has_include("core/ops/elementwise.h")
#include "core/ops/elementwise.h"
#define MF_HAVE_ELEMENTWISE_OPS 1
#endif
#if __has_include("core/ops/reduce.h")
#include "core/ops/reduce.h"
#define MF_HAVE_REDUCE_OPS 1
#endif
#if __has_include("core/ops/loss.h")
#include "core/ops/loss.h"
#define MF_HAVE_LOSS_OPS 1
#endif

using namespace mf;

namespace {

using Outputs = std::vector<std::vector<float>>;

Tensor uniform_tensor(const Shape& s, uint64_t seed, float lo = -1, float hi = 1, bool requires_grad = false) {
  const std::vector<float> v = test::uniform_floats(s.numel(), seed, lo, hi);
  Tensor t = Tensor::from(s, v.data());
  if (requires_grad) t.set_requires_grad(true);
  return t;
}

std::vector<float> values(const Tensor& t) {
  REQUIRE(t.defined());
  Tensor c = t.contiguous();
  return std::vector<float>(c.data(), c.data() + c.numel());
}

// Runs f with 1 and with 2 threads and requires bit-identical results.
template <class F>
void check_thread_invariance(const char* what, F&& f) {
  INFO(std::string(what));
  test::ThreadRestore restore;
  set_num_threads(1);
  const Outputs one = f();
  set_num_threads(2);
  REQUIRE(num_threads() == 2);
  const Outputs two = f();
  REQUIRE(one.size() == two.size());
  for (size_t i = 0; i < one.size(); ++i) {
    CAPTURE(i);
    REQUIRE(one[i].size() == two[i].size());
    REQUIRE(!one[i].empty());
    CHECK(std::memcmp(one[i].data(), two[i].data(), sizeof(float) * one[i].size()) == 0);
  }
}

// Seeds backward of y with a fixed random gradient.
void backward_with_random_seed(const Tensor& y, uint64_t seed) {
  Tensor dy = uniform_tensor(y.shape(), seed);
  backward(y, &dy);
}

}  // namespace

TEST_CASE("determinism: softmax, log_softmax forward and backward, 1 vs 2 threads") {
  check_thread_invariance("softmax", [] {
    Tensor x = uniform_tensor({256, 300}, 1, -4, 4, true);
    Tensor y = softmax(x);
    backward_with_random_seed(y, 2);
    return Outputs{values(y), values(x.grad())};
  });
  check_thread_invariance("log_softmax", [] {
    Tensor x = uniform_tensor({256, 300}, 3, -4, 4, true);
    Tensor y = log_softmax(x);
    backward_with_random_seed(y, 4);
    return Outputs{values(y), values(x.grad())};
  });
}

TEST_CASE("determinism: layer_norm forward and all gradients, 1 vs 2 threads") {
  check_thread_invariance("layer_norm", [] {
    Tensor x = uniform_tensor({8, 64, 192}, 5, -2, 3, true);  // 512 rows: several param-gradient blocks
    Tensor gamma = uniform_tensor({192}, 6, 0.5, 1.5, true);
    Tensor beta = uniform_tensor({192}, 7, -1, 1, true);
    Tensor y = layer_norm(x, gamma, beta);
    backward_with_random_seed(y, 8);
    return Outputs{values(y), values(x.grad()), values(gamma.grad()), values(beta.grad())};
  });
  check_thread_invariance("layer_norm_backward_params kernel, 5000 rows", [] {
    const int64_t rows = 5000, D = 64;
    const auto dy = test::uniform_floats(rows * D, 9, -1, 1), x = test::uniform_floats(rows * D, 10, -1, 1);
    const auto mean = test::uniform_floats(rows, 11, -0.1f, 0.1f), rstd = test::uniform_floats(rows, 12, 0.5f, 2.0f);
    std::vector<float> dgamma(D, 0.0f), dbeta(D, 0.0f);
    layer_norm_backward_params(dgamma.data(), dbeta.data(), dy.data(), x.data(), mean.data(), rstd.data(), rows, D);
    return Outputs{dgamma, dbeta};
  });
}

TEST_CASE("determinism: cross_entropy (hard and soft targets), 1 vs 2 threads") {
  check_thread_invariance("cross_entropy", [] {
    Tensor logits = uniform_tensor({512, 100}, 13, -3, 3, true);
    Rng rng(14);
    IndexTensor t = IndexTensor::empty({512});
    for (int64_t i = 0; i < 512; ++i) t.data()[i] = i % 17 == 0 ? -100 : static_cast<int32_t>(rng.below(100));
    Tensor loss = cross_entropy(logits, t);
    backward(loss);
    return Outputs{values(loss), values(logits.grad())};
  });
  check_thread_invariance("cross_entropy_with_probs", [] {
    Tensor logits = uniform_tensor({256, 200}, 15, -3, 3, true);
    Tensor probs = softmax(uniform_tensor({256, 200}, 16, -2, 2)).detach();
    probs.set_requires_grad(true);
    Tensor loss = cross_entropy_with_probs(logits, probs);
    backward(loss);
    return Outputs{values(loss), values(logits.grad()), values(probs.grad())};
  });
}

TEST_CASE("determinism: dropout mask and gradient, 1 vs 2 threads") {
  check_thread_invariance("dropout", [] {
    Tensor x = uniform_tensor({300001}, 17, 0.5, 1.5, true);
    Tensor y = dropout(x, 0.3, Rng(18).split(2), 123, true);
    backward_with_random_seed(y, 19);
    return Outputs{values(y), values(x.grad())};
  });
}

TEST_CASE("determinism: embedding / index_select0 scatter-add backward, 1 vs 2 threads") {
  check_thread_invariance("embedding", [] {
    Tensor w = uniform_tensor({64, 128}, 20, -1, 1, true);
    Rng rng(21);
    IndexTensor ids = IndexTensor::empty({8, 512});
    for (int64_t i = 0; i < ids.numel(); ++i) ids.data()[i] = static_cast<int32_t>(rng.below(64));  // many repeats
    Tensor e = embedding(w, ids);
    backward_with_random_seed(e, 22);
    return Outputs{values(e), values(w.grad())};
  });
  check_thread_invariance("index_select0", [] {
    Tensor x = uniform_tensor({100, 4, 16}, 23, -1, 1, true);
    Rng rng(24);
    IndexTensor idx = IndexTensor::empty({2000});
    for (int64_t i = 0; i < 2000; ++i) idx.data()[i] = static_cast<int32_t>(rng.below(100));
    Tensor s = index_select0(x, idx);
    backward_with_random_seed(s, 25);
    return Outputs{values(s), values(x.grad())};
  });
}

TEST_CASE("determinism: argmin_rows, 1 vs 2 threads") {
  check_thread_invariance("argmin_rows", [] {
    Tensor d = uniform_tensor({1000, 300}, 26, 0, 4);
    IndexTensor idx = argmin_rows(d);
    std::vector<float> as_float(idx.numel());
    for (int64_t i = 0; i < idx.numel(); ++i) as_float[i] = static_cast<float>(idx.data()[i]);
    return Outputs{as_float};
  });
}

#ifdef MF_HAVE_LINALG_OPS
TEST_CASE("determinism: matmul and linear (core/ops/linalg.h), 1 vs 2 threads") {
  check_thread_invariance("matmul with a shared right operand", [] {
    Tensor a = uniform_tensor({2, 64, 96}, 30, -1, 1, true);
    Tensor b = uniform_tensor({96, 80}, 31, -1, 1, true);
    Tensor c = matmul(a, b);
    backward_with_random_seed(c, 32);
    return Outputs{values(c), values(a.grad()), values(b.grad())};
  });
  check_thread_invariance("linear", [] {
    Tensor x = uniform_tensor({256, 64}, 33, -1, 1, true);
    Tensor w = uniform_tensor({48, 64}, 34, -1, 1, true);
    Tensor bias = uniform_tensor({48}, 35, -1, 1, true);
    Tensor y = linear(x, w, bias);
    backward_with_random_seed(y, 36);
    return Outputs{values(y), values(x.grad()), values(w.grad()), values(bias.grad())};
  });
}
#endif

#ifdef MF_HAVE_CONV_OPS
TEST_CASE("determinism: conv1d and upsample_nearest_x2 (core/ops/conv.h), 1 vs 2 threads") {
  check_thread_invariance("conv1d", [] {
    Tensor x = uniform_tensor({4, 16, 100}, 40, -1, 1, true);
    Tensor w = uniform_tensor({32, 16, 5}, 41, -1, 1, true);
    Tensor bias = uniform_tensor({32}, 42, -1, 1, true);
    Tensor y = conv1d(x, w, bias, 1, 2, 1);
    backward_with_random_seed(y, 43);
    return Outputs{values(y), values(x.grad()), values(w.grad()), values(bias.grad())};
  });
  check_thread_invariance("upsample_nearest_x2", [] {
    Tensor x = uniform_tensor({4, 32, 300}, 44, -1, 1, true);
    Tensor y = upsample_nearest_x2(x);
    backward_with_random_seed(y, 45);
    return Outputs{values(y), values(x.grad())};
  });
}
#endif

#ifdef MF_HAVE_ELEMENTWISE_OPS
TEST_CASE("determinism: broadcasting binary ops and activations (core/ops/elementwise.h), 1 vs 2 threads") {
  check_thread_invariance("mul / add with broadcasting", [] {
    Tensor a = uniform_tensor({64, 32, 48}, 50, -1, 1, true);
    Tensor b = uniform_tensor({32, 1}, 51, -1, 1, true);  // gradient summed over broadcast dims
    Tensor c = uniform_tensor({48}, 52, -1, 1, true);
    Tensor y = add(mul(a, b), c);
    backward_with_random_seed(y, 53);
    return Outputs{values(y), values(a.grad()), values(b.grad()), values(c.grad())};
  });
  check_thread_invariance("gelu, silu, exp", [] {
    Tensor x = uniform_tensor({200, 300}, 54, -3, 3, true);
    Tensor y = add(add(gelu(x), silu(x)), exp(x));
    backward_with_random_seed(y, 55);
    return Outputs{values(y), values(x.grad())};
  });
}
#endif

#ifdef MF_HAVE_REDUCE_OPS
TEST_CASE("determinism: sum / mean / cumsum (core/ops/reduce.h), 1 vs 2 threads") {
  check_thread_invariance("sum over an inner axis, mean_all", [] {
    Tensor x = uniform_tensor({64, 300, 8}, 56, -1, 1, true);
    Tensor s = sum(x, 1);
    Tensor m = mean_all(x);
    backward_with_random_seed(s, 57);
    return Outputs{values(s), values(m), values(x.grad())};
  });
  check_thread_invariance("cumsum over time", [] {
    Tensor x = uniform_tensor({16, 500, 12}, 58, -1, 1, true);
    Tensor y = cumsum(x, 1);
    backward_with_random_seed(y, 59);
    return Outputs{values(y), values(x.grad())};
  });
}
#endif

#ifdef MF_HAVE_LOSS_OPS
TEST_CASE("determinism: mse_loss and smooth_l1_loss (core/ops/loss.h), 1 vs 2 threads") {
  check_thread_invariance("mse_loss, smooth_l1_loss", [] {
    Tensor pred = uniform_tensor({300, 257}, 60, -2, 2, true);
    Tensor target = uniform_tensor({300, 257}, 61, -2, 2);
    Tensor l2 = mse_loss(pred, target);
    backward(l2);
    std::vector<float> grad_l2 = values(pred.grad());
    Tensor pred2 = uniform_tensor({300, 257}, 60, -2, 2, true);
    Tensor l1 = smooth_l1_loss(pred2, target, 0.5f);
    backward(l1);
    return Outputs{values(l2), grad_l2, values(l1), values(pred2.grad())};
  });
}
#endif

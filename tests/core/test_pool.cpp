// The activation arena (core/pool.h): once warm, a training step makes no system allocation.
// Checked two ways:
//   1. BufferPool's own counter of blocks taken from the system (tensor buffers, tape nodes);
//   2. a counting hook on every global operator new of this test binary and, outside
//      sanitizer builds, on malloc / calloc / realloc / aligned_alloc / memalign (they forward
//      to glibc's __libc_* entry points), which also sees the GEMM scratch buffers, OpenMP and
//      anything else that would bypass the pool.
// Warm-up is two steps (why: see the test). The step is a small conv + MLP model built from core
// ops only (conv1d, linear, layer_norm, gelu, silu, softmax, cross_entropy, smooth_l1, embedding,
// concat, views, dropout, cumsum, matmul) with its backward and an in-place SGD update, run at
// 1 and 2 threads.
#include <doctest/doctest.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <vector>

#include "core/autograd.h"
#include "core/ops/conv.h"
#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/loss.h"
#include "core/ops/nn.h"
#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "core/pool.h"
#include "core/rng.h"

#include "tests/support/allocation_counter.h"  // the counting hooks (g_heap_calls)

namespace {

using namespace mf;

Tensor random_param(const Shape& s, Rng& rng, float scale) {
  Tensor t = Tensor::empty(s);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = rng.uniform(-scale, scale);
  t.set_requires_grad(true);
  return t;
}

// A model touching most ops; shapes are small but large enough for the packed, parallel GEMM
// path (linear 128 x 192 x 64) and the parallel elementwise kernels.
struct TinyModel {
  static constexpr int kParams = 9;
  Tensor conv_w, conv_b, ln_g, ln_b, w1, b1, w2, b2, table;
  Tensor* params[kParams] = {&conv_w, &conv_b, &ln_g, &ln_b, &w1, &b1, &w2, &b2, &table};
  explicit TinyModel(Rng& rng)
      : conv_w(random_param({32, 16, 3}, rng, 0.2f)),
        conv_b(random_param({32}, rng, 0.1f)),
        ln_g(random_param({64}, rng, 1.0f)),
        ln_b(random_param({64}, rng, 0.1f)),
        w1(random_param({192, 64}, rng, 0.1f)),
        b1(random_param({192}, rng, 0.1f)),
        w2(random_param({10, 192}, rng, 0.1f)),
        b2(random_param({10}, rng, 0.1f)),
        table(random_param({20, 64}, rng, 0.5f)) {}
};

// The embedding's last 16 of 64 columns through views (transpose, narrow) kept on the tape.
Tensor narrow_cols(const Tensor& emb) { return emb.transpose_last2().narrow0(48, 16).transpose_last2(); }

// One training step: forward, backward, SGD. x [8, 16, 32], ids [128], targets [128].
// `parts` is the caller's list for concat (capacity reserved once, so building it does not
// allocate); nothing else here touches the heap outside the engine.
float train_step(TinyModel& m, const Tensor& x, const IndexTensor& ids, const IndexTensor& targets,
                 const Tensor& regress_target, const Rng& drop_rng, uint64_t step, std::vector<Tensor>& parts) {
  Tensor h = conv1d(x, m.conv_w, m.conv_b, /*stride=*/2, /*padding=*/1, /*dilation=*/1);  // [8, 32, 16]
  h = silu(h).reshape({128, 32});                                                      // [128, 32]
  parts.clear();
  parts.push_back(h.transpose_last2().narrow0(16, 16).transpose_last2());              // [128, 16]
  parts.push_back(h);
  parts.push_back(narrow_cols(embedding(m.table, ids)));                               // [128, 16]
  Tensor z = concat(parts, 1);                                                         // [128, 64]
  z = layer_norm(z, m.ln_g, m.ln_b);
  z = gelu(linear(z, m.w1, m.b1));                                                     // [128, 192]
  z = dropout(z, 0.1, drop_rng, step * uint64_t{1 << 20}, true);
  z = add(z, cumsum(z, 0) * 1e-3f);
  Tensor logits = linear(z, m.w2, m.b2);                                               // [128, 10]
  Tensor loss = cross_entropy(logits, targets);
  Tensor p = softmax(logits);
  loss = add(loss, smooth_l1_loss(p, regress_target));
  loss = add(loss, mean_all(matmul(p.transpose_last2(), p)) * 0.01f);
  parts.clear();
  backward(loss);
  const float value = loss.item();
  for (Tensor* w : m.params) {
    Tensor g = w->grad();
    for (int64_t i = 0; i < w->numel(); ++i) w->data()[i] -= 0.05f * g.data()[i];
    w->zero_grad();
  }
  return value;
}

}  // namespace

TEST_CASE("pool: a warm training step makes no system allocation (counting hooks), 1 and 2 threads") {
  const int saved = mf::num_threads();
  for (int threads : {1, 2}) {
    mf::set_num_threads(threads);
    Rng rng(2026);
    TinyModel model(rng);
    Tensor x = Tensor::empty({8, 16, 32});
    for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = static_cast<float>(rng.normal());
    IndexTensor ids = IndexTensor::empty({128}), targets = IndexTensor::empty({128});
    for (int64_t i = 0; i < 128; ++i) {
      ids.data()[i] = static_cast<int32_t>(rng.below(20));
      targets.data()[i] = static_cast<int32_t>(i * 7 % 10);
    }
    Tensor target = Tensor::full({128, 10}, 0.1f);
    const Rng drop_rng(7);

    std::vector<Tensor> parts;
    parts.reserve(8);
    // Warm-up: step 0 fills the pool and creates the parameters' gradient buffers; those reuse
    // blocks the step-0 backward had just freed, so step 1 still adds the blocks the forward
    // needs while the gradients are alive. From step 2 on the set of blocks is fixed.
    const float first = train_step(model, x, ids, targets, target, drop_rng, 0, parts);
    train_step(model, x, ids, targets, target, drop_rng, 1, parts);
    float last = first;
    const uint64_t pool_before = BufferPool::instance().stats().system_allocs;
    const uint64_t heap_before = g_heap_calls.load();
    for (uint64_t step = 2; step <= 4; ++step) last = train_step(model, x, ids, targets, target, drop_rng, step, parts);
    const uint64_t pool_after = BufferPool::instance().stats().system_allocs;
    const uint64_t heap_after = g_heap_calls.load();
    INFO("threads = ", threads, ", loss ", first, " -> ", last);
    CHECK(pool_after == pool_before);
    CHECK(heap_after == heap_before);
    CHECK(last < first);  // the step really trains (the gradients are not all zero)
  }
  mf::set_num_threads(saved);
}

TEST_CASE("pool: the counting hooks see allocations (the check above can fail)") {
  const uint64_t pool_before = BufferPool::instance().stats().system_allocs;
  const uint64_t heap_before = g_heap_calls.load();
  // A size no earlier test used: the pool must go to the system, and so must a std::vector.
  Tensor big = Tensor::empty({7, 1000003});
  std::vector<int>* v = new std::vector<int>(12345);
  CHECK(BufferPool::instance().stats().system_allocs > pool_before);
  CHECK(g_heap_calls.load() >= heap_before + 2);
  delete v;
  big = Tensor();
  BufferPool::instance().trim();
#ifdef MF_COUNT_MALLOC
  const uint64_t before_malloc = g_heap_calls.load();
  void* p = std::malloc(77);
  CHECK(g_heap_calls.load() == before_malloc + 1);
  std::free(p);
#endif
}

TEST_CASE("pool: blocks are 64-byte aligned and reused by size class") {
  BufferPool& pool = BufferPool::instance();
  void* a = pool.acquire(1000);
  CHECK(reinterpret_cast<uintptr_t>(a) % 64 == 0);
  pool.release(a, 1000);
  const uint64_t before = pool.stats().system_allocs;
  void* b = pool.acquire(1010);  // same class as 1000 (1024-byte blocks)
  CHECK(b == a);
  CHECK(pool.stats().system_allocs == before);
  void* c = pool.acquire(5000);  // another class: a new block
  CHECK(c != b);
  CHECK(reinterpret_cast<uintptr_t>(c) % 64 == 0);
  pool.release(b, 1010);
  pool.release(c, 5000);
}


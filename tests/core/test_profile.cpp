// core/profile.h: off, it records nothing; on, a forward pass charges each op's time to
// "fwd <op>", backward each node to "bwd <op>", with the GEMM work 2 M N K counted where the
// product ran (the matmul forward: one [M, K] x [K, N]; its backward: two products of the same
// size), phases (Scope) sum their wall time and the GEMM work inside, and only the enabling
// thread is counted.
#include <doctest/doctest.h>

#include <string>
#include <thread>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/reduce.h"
#include "core/profile.h"

namespace {

using namespace mf;

const prof::Entry* find(const std::vector<prof::Entry>& list, const std::string& name) {
  for (const prof::Entry& e : list)
    if (e.name == name) return &e;
  return nullptr;
}

void forward_backward(int64_t M, int64_t K, int64_t N) {
  Tensor a = Tensor::full({M, K}, 0.5f), b = Tensor::full({K, N}, 0.25f);
  a.set_requires_grad(true);
  b.set_requires_grad(true);
  prof::forward_start();
  Tensor loss = sum_all(relu(matmul(a, b)));
  backward(loss);
}

}  // namespace

TEST_CASE("profile: off records nothing, on charges ops, GEMM work and phases to the enabling thread only") {
  const int64_t M = 64, K = 48, N = 40;  // above the direct kernel's size: the packed path
  prof::enable(false);
  forward_backward(M, K, N);
  CHECK(prof::ops().empty());
  CHECK(prof::phases().empty());

  prof::enable(true);
  {
    const prof::Scope timed("step");
    forward_backward(M, K, N);
  }
  std::thread other([&] { forward_backward(M, K, N); });  // not the profiled thread
  other.join();
  prof::g_enabled = false;
  const std::vector<prof::Entry> ops = prof::ops(), phases = prof::phases();
  const prof::Entry* fm = find(ops, "fwd matmul");
  const prof::Entry* bm = find(ops, "bwd matmul");
  const prof::Entry* fr = find(ops, "fwd relu");
  REQUIRE(fm);
  REQUIRE(bm);
  REQUIRE(fr);
  CHECK(fm->calls == 1);
  CHECK(bm->calls == 1);
  CHECK(fm->flops == doctest::Approx(2.0 * M * K * N));
  CHECK(bm->flops == doctest::Approx(2 * 2.0 * M * K * N));  // dA = dY B^T, dB = A^T dY
  CHECK(fr->flops == 0.0);
  CHECK(fm->ms >= 0.0);
  REQUIRE(phases.size() == 1);
  CHECK(phases[0].name == "step");
  CHECK(phases[0].calls == 1);
  CHECK(phases[0].flops == doctest::Approx(3 * 2.0 * M * K * N));
  double op_ms = 0;
  for (const prof::Entry& e : ops) op_ms += e.ms;
  CHECK(op_ms <= phases[0].ms + 1e-6);
  prof::enable(false);
}

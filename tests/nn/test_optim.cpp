// AdamW against torch.optim.AdamW trajectories, its SIMD kernels against the scalar reference,
// thread determinism, the skip rules, and clip_grad_norm against torch.nn.utils.clip_grad_norm_.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "nn/optim.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

// Sets a leaf's accumulated gradient directly (what backward would leave there).
void set_grad(Tensor& p, const Tensor& g) {
  if (g.defined()) {
    Tensor c = g.clone();
    p.impl()->grad = c.impl_ptr();
  } else {
    p.impl()->grad.reset();
  }
}

// Runs the fixture's 6-step AdamW trajectory; returns the worst problem or "".
void run_adamw_fixture() {
  test::Fixture fx("nn_optim.mfx");
  const auto& hyper = fx["hyper"].data;
  const auto& lrs = fx["lr"].data;
  std::vector<Tensor> p(3);
  for (int i = 0; i < 3; ++i) {
    p[i] = fx["p" + std::to_string(i) + "_init"].as_float();
    p[i].set_requires_grad(true);
  }
  AdamWOptions o;
  o.beta1 = hyper[0];
  o.beta2 = hyper[1];
  o.eps = hyper[2];
  o.weight_decay = hyper[3];
  // Group 0: p0, p2 with the default weight decay; group 1: p1 without decay (as the fixture).
  AdamW opt({ParamGroup{{{"p0", p[0]}, {"p2", p[2]}}, -1.0}, ParamGroup{{{"p1", p[1]}}, 0.0}}, o);
  for (size_t s = 1; s <= lrs.size(); ++s) {
    opt.set_lr(lrs[s - 1]);
    for (int i = 0; i < 3; ++i) {
      const std::string gname = "g" + std::to_string(i) + "_step" + std::to_string(s);
      set_grad(p[i], fx.has(gname) ? fx[gname].as_float() : Tensor());
    }
    opt.step();
    for (int i = 0; i < 3; ++i) {
      INFO("param p" << i << " after step " << s);
      // float32 arithmetic in a different order than torch's: a few ulp of |p| ~ 1.
      CHECK_ALLCLOSE(p[i], fx["p" + std::to_string(i) + "_step" + std::to_string(s)].as_float(), 2e-6, 1e-5);
    }
  }
  const int64_t i0 = opt.find("p0"), i1 = opt.find("p1"), i2 = opt.find("p2");
  REQUIRE(i0 >= 0);
  CHECK(opt.state(i0).step == 6);
  CHECK(opt.state(i1).step == 6);
  CHECK(opt.state(i2).step == 5);  // no gradient at step 3: skipped, as torch does
  CHECK(opt.num_steps() == 6);
  for (int i = 0; i < 3; ++i) {
    const size_t k = static_cast<size_t>(opt.find("p" + std::to_string(i)));
    CHECK_ALLCLOSE(opt.state(k).exp_avg, fx["m" + std::to_string(i)].as_float(), 1e-7, 1e-5);
    CHECK_ALLCLOSE(opt.state(k).exp_avg_sq, fx["v" + std::to_string(i)].as_float(), 1e-9, 1e-5);
  }
}

}  // namespace

TEST_CASE("AdamW: six steps match torch.optim.AdamW (param groups, lr changes, a skipped grad), every ISA") {
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    INFO("isa " << isa_name(isa));
    set_isa_for_testing(isa);
    run_adamw_fixture();
  }
}

TEST_CASE("AdamW kernel: SIMD copies match the scalar reference on awkward sizes") {
  test::IsaRestore restore;
  AdamWOptions o;
  o.lr = 3e-3;
  o.beta1 = 0.9;
  o.beta2 = 0.99;
  o.weight_decay = 0.05;
  const AdamWConstants c = adamw_constants(o, o.weight_decay, 7);
  for (int64_t n : test::kAwkwardSizes) {
    const Tensor p0 = test::uniform_tensor({n}, 10 + n, -1, 1), m0 = test::uniform_tensor({n}, 20 + n, -0.1f, 0.1f);
    const Tensor v0 = test::uniform_tensor({n}, 30 + n, 0, 0.01f), g = test::uniform_tensor({n}, 40 + n, -2, 2);
    Tensor pr = p0.clone(), mr = m0.clone(), vr = v0.clone();
    adamw_update_reference(pr.data(), mr.data(), vr.data(), g.data(), n, c);
    for (Isa isa : available_isas()) {
      INFO("n " << n << ", isa " << isa_name(isa));
      set_isa_for_testing(isa);
      Tensor p = p0.clone(), m = m0.clone(), v = v0.clone();
      adamw_update(p.data(), m.data(), v.data(), g.data(), n, c);
      // The vector bodies fuse one multiply-add: 1-2 ulp apart from the scalar reference.
      CHECK_ALLCLOSE(p, pr, 1e-7, 1e-6);
      CHECK_ALLCLOSE(m, mr, 1e-9, 1e-6);
      CHECK_ALLCLOSE(v, vr, 1e-12, 1e-6);
    }
  }
}

TEST_CASE("AdamW kernel: bit-identical with 1 and 2 threads (several chunks)") {
  test::ThreadRestore restore;
  const int64_t n = 70001;  // > 4 chunks of 16384, odd tail
  AdamWOptions o;
  const AdamWConstants c = adamw_constants(o, 0.01, 3);
  const Tensor p0 = test::uniform_tensor({n}, 1, -1, 1), m0 = test::uniform_tensor({n}, 2, -0.1f, 0.1f);
  const Tensor v0 = test::uniform_tensor({n}, 3, 0, 0.01f), g = test::uniform_tensor({n}, 4, -1, 1);
  Tensor p[2], m[2], v[2];
  for (int t = 0; t < 2; ++t) {
    set_num_threads(t + 1);
    p[t] = p0.clone();
    m[t] = m0.clone();
    v[t] = v0.clone();
    adamw_update(p[t].data(), m[t].data(), v[t].data(), g.data(), n, c);
  }
  CHECK(std::memcmp(p[0].data(), p[1].data(), sizeof(float) * n) == 0);
  CHECK(std::memcmp(m[0].data(), m[1].data(), sizeof(float) * n) == 0);
  CHECK(std::memcmp(v[0].data(), v[1].data(), sizeof(float) * n) == 0);
  CHECK(std::memcmp(p[0].data(), p0.data(), sizeof(float) * n) != 0);  // it did update
}

TEST_CASE("AdamW: frozen and gradient-less parameters are skipped, bad options and states throw") {
  Tensor a = Tensor::full({4}, 1.0f), b = Tensor::full({4}, 1.0f), c = Tensor::full({4}, 1.0f);
  a.set_requires_grad(true);
  b.set_requires_grad(true);
  c.set_requires_grad(true);
  AdamWOptions o;
  o.lr = 0.1;
  o.weight_decay = 0.5;
  AdamW opt({{"a", a}, {"b", b}, {"c", c}}, o);
  set_grad(a, Tensor::full({4}, 1.0f));
  set_grad(b, Tensor::full({4}, 1.0f));
  b.set_requires_grad(false);  // frozen after its gradient was computed
  opt.step();                  // c has no gradient at all
  CHECK(a.at(0) != 1.0f);
  CHECK(b.at(0) == 1.0f);  // no weight decay either
  CHECK(c.at(0) == 1.0f);
  CHECK(opt.state(0).step == 1);
  CHECK(opt.state(1).step == 0);
  CHECK(opt.state(2).step == 0);
  // First step by hand: p = 1*(1 - 0.1*0.5) - 0.1/(1-0.9) * 0.1 / (sqrt(0.001)/sqrt(0.001) + 1e-8).
  const double m = 0.1, v = 0.001;
  const double expect = 1.0 * (1.0 - 0.05) - (0.1 / 0.1) * m / (std::sqrt(v) / std::sqrt(1 - 0.999) + 1e-8);
  CHECK(a.at(0) == doctest::Approx(expect).epsilon(1e-6));

  opt.zero_grad();
  CHECK(a.grad().at(0) == 0.0f);

  CHECK_THROWS_AS(opt.set_state("nope", {}), std::invalid_argument);
  CHECK_THROWS_AS(opt.set_state("a", AdamWParamState{1, Tensor::zeros({5}), Tensor::zeros({5})}), ShapeError);
  CHECK_THROWS_AS(AdamW({{"a", a}, {"a2", a}}, o), std::invalid_argument);  // same tensor twice
  CHECK_THROWS_AS(AdamW({{"a", a}, {"a", b}}, o), std::invalid_argument);   // same name twice
  AdamWOptions bad = o;
  bad.beta2 = 1.0;
  CHECK_THROWS_WITH_AS(AdamW({{"a", a}}, bad), doctest::Contains("beta2"), std::invalid_argument);
  bad = o;
  bad.lr = -1;
  CHECK_THROWS_WITH_AS(AdamW({{"a", a}}, bad), doctest::Contains("lr"), std::invalid_argument);
}

TEST_CASE("clip_grad_norm: matches torch.nn.utils.clip_grad_norm_, thread-independent, leaves small norms alone") {
  test::Fixture fx("nn_optim.mfx");
  std::vector<Tensor> ps;
  for (int i = 0; i < 3; ++i) {
    Tensor g = fx["clip_g" + std::to_string(i)].as_float();
    Tensor p = Tensor::zeros(g.shape());
    p.set_requires_grad(true);
    set_grad(p, g);
    ps.push_back(p);
  }
  Tensor no_grad = Tensor::zeros({3});
  no_grad.set_requires_grad(true);
  ps.push_back(no_grad);  // no gradient: ignored
  const double norm = clip_grad_norm(ps, 0.5);
  // torch sums per-parameter float norms; we sum squares in double: agree to float precision.
  CHECK(norm == doctest::Approx(fx["clip_total_norm"].data[0]).epsilon(1e-6));
  for (int i = 0; i < 3; ++i) CHECK_ALLCLOSE(ps[i].grad(), fx["clip_out" + std::to_string(i)].as_float(), 1e-7, 1e-6);
  CHECK_FALSE(no_grad.grad().defined());

  // Below max_norm: nothing changes (coefficient clamped to 1).
  const Tensor before = ps[0].grad().clone();
  const double norm2 = clip_grad_norm(ps, 100.0);
  CHECK(norm2 == doctest::Approx(0.5).epsilon(1e-5));
  CHECK(std::memcmp(before.data(), ps[0].grad().data(), sizeof(float) * before.numel()) == 0);

  // A non-finite norm is returned, gradients untouched.
  Tensor bad = Tensor::zeros({2});
  bad.set_requires_grad(true);
  const float vals[2] = {1.0f, NAN};
  set_grad(bad, Tensor::from({2}, vals));
  CHECK(std::isnan(clip_grad_norm(std::vector<Tensor>{bad}, 1.0)));
  CHECK(bad.grad().at(0) == 1.0f);

  // Large gradient: the same bits with 1 and 2 threads; equals a plain double sum.
  test::ThreadRestore restore;
  Tensor big = Tensor::zeros({50000});
  big.set_requires_grad(true);
  set_grad(big, test::uniform_tensor({50000}, 9, -1, 1));
  double sum = 0;
  for (int64_t i = 0; i < 50000; ++i) sum += static_cast<double>(big.grad().data()[i]) * big.grad().data()[i];
  set_num_threads(1);
  const double n1 = grad_norm({big});
  set_num_threads(2);
  const double n2 = grad_norm({big});
  CHECK(n1 == n2);
  CHECK(n1 == doctest::Approx(std::sqrt(sum)).epsilon(1e-12));
}

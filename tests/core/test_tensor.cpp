// Tensor storage, views and their gradients.
#include <doctest/doctest.h>

#include "core/autograd.h"
#include "core/tensor.h"
#include "tests/support/check.h"
#include "tests/support/gradcheck.h"

using namespace mf;

TEST_CASE("tensor: creation, shape and element access") {
  const float v[6] = {1, 2, 3, 4, 5, 6};
  Tensor t = Tensor::from({2, 3}, v);
  CHECK(t.ndim() == 2);
  CHECK(t.numel() == 6);
  CHECK(t.is_contiguous());
  CHECK(t.at(4) == 5.0f);
  CHECK(Tensor::zeros({3}).at(2) == 0.0f);
  CHECK(Tensor::full({2, 2}, 7.0f).at(3) == 7.0f);
  CHECK_THROWS_AS(t.at(6), std::out_of_range);
  CHECK_THROWS_AS(Tensor::empty({2, -1}), ShapeError);
}

TEST_CASE("tensor: views share storage, contiguous copies only when needed") {
  const float v[6] = {1, 2, 3, 4, 5, 6};
  Tensor t = Tensor::from({2, 3}, v);
  Tensor tt = t.transpose_last2();
  CHECK(tt.shape() == Shape{3, 2});
  CHECK_FALSE(tt.is_contiguous());
  CHECK(tt.at(1) == 4.0f);  // tt[0,1] = t[1,0]
  Tensor c = tt.contiguous();
  CHECK(c.is_contiguous());
  CHECK(c.data() != t.data());
  CHECK(t.contiguous().data() == t.data());
  Tensor r = t.reshape({3, -1});
  CHECK(r.shape() == Shape{3, 2});
  CHECK(r.data() == t.data());
  CHECK_THROWS_AS(tt.reshape({6}), ShapeError);
  CHECK_THROWS_AS(t.reshape({4, 2}), ShapeError);
  Tensor n = t.narrow0(1, 1);
  CHECK(n.shape() == Shape{1, 3});
  CHECK(n.at(0) == 4.0f);
  CHECK(t.select0(1).shape() == Shape{3});
  CHECK_THROWS_AS(t.narrow0(1, 2), ShapeError);
  const float expect[6] = {1, 4, 2, 5, 3, 6};
  CHECK_ALLCLOSE(c, Tensor::from({3, 2}, expect), 0.0, 0.0);
}

TEST_CASE("tensor: shape errors name the op and both shapes") {
  Tensor t = Tensor::zeros({2, 3});
  try {
    t.reshape({5});
    FAIL("expected ShapeError");
  } catch (const ShapeError& e) {
    std::string m = e.what();
    CHECK(m.find("reshape") != std::string::npos);
    CHECK(m.find("[2, 3]") != std::string::npos);
    CHECK(m.find("[5]") != std::string::npos);
  }
}

TEST_CASE("autograd: view gradients (double precision finite differences)") {
  // tolerances: eps 1e-6, atol 1e-5, rtol 1e-3 (torch gradcheck defaults)
  auto x = test::random_input({2, 3, 4}, 1);
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return in[0].transpose_last2().contiguous(); },
                  std::vector<TensorD>{x});
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return in[0].reshape({4, 6}); }, std::vector<TensorD>{x});
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return in[0].narrow0(1, 1).contiguous(); },
                  std::vector<TensorD>{x});
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return in[0].select0(0).clone(); }, std::vector<TensorD>{x});
}

TEST_CASE("autograd: detach, no_grad and leaves") {
  Tensor w = Tensor::full({3}, 2.0f);
  w.set_requires_grad(true);
  CHECK(w.requires_grad());
  CHECK_FALSE(w.detach().requires_grad());
  CHECK(w.detach().data() == w.data());
  {
    NoGradGuard ng;
    Tensor v = w.reshape({1, 3});
    CHECK_FALSE(v.requires_grad());
  }
  Tensor v = w.reshape({1, 3});
  CHECK(v.requires_grad());
  CHECK_THROWS_AS(v.set_requires_grad(true), std::logic_error);
  CHECK_THROWS_AS(backward(v), ShapeError);  // not a one-element root
}

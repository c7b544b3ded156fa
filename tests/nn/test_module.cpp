// Module registry: hierarchical names, order, modes, freezing, misuse.
#include <doctest/doctest.h>

#include <memory>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "core/ops/reduce.h"
#include "nn/layers.h"
#include "nn/module.h"

using namespace mf;

namespace {

std::vector<std::string> names_of(const std::vector<NamedTensor>& v) {
  std::vector<std::string> out;
  for (const auto& nt : v) out.push_back(nt.name);
  return out;
}

struct Block : Module {
  std::shared_ptr<Sequential> encoder;
  std::shared_ptr<Linear> head;
  Tensor scale, running;
  explicit Block(Rng& rng) : Module("Block") {
    scale = register_parameter("scale", Tensor::full({1}, 2.0f));  // own parameters come first
    encoder = register_module("encoder", std::make_shared<Sequential>());
    encoder->emplace_back<Conv1d>(rng, 3, 4, 3, 1, 1);
    encoder->emplace_back<ReLU>();
    auto inner = encoder->emplace_back<Sequential>();
    inner->emplace_back<Conv1d>(rng, 4, 4, 1, 1, 0, 1, /*bias=*/false);
    head = register_module("head", std::make_shared<Linear>(rng, 4, 2));
    running = register_buffer("running", Tensor::zeros({4}));
  }
};

}  // namespace

TEST_CASE("module: hierarchical names in registration order, like torch's state_dict") {
  Rng rng(1);
  Block b(rng);
  CHECK(names_of(b.named_parameters()) ==
        std::vector<std::string>{"scale", "encoder.0.weight", "encoder.0.bias", "encoder.2.0.weight", "head.weight", "head.bias"});
  CHECK(names_of(b.named_buffers()) == std::vector<std::string>{"running"});
  CHECK(b.parameters().size() == 6);
  CHECK(b.num_parameters() == 1 + 4 * 3 * 3 + 4 + 4 * 4 * 1 + 2 * 4 + 2);
  // A child lists names relative to itself.
  CHECK(names_of(b.encoder->named_parameters()) == std::vector<std::string>{"0.weight", "0.bias", "2.0.weight"});
  // The tensors carry their full names (for error messages), also those registered before
  // their module had a parent.
  CHECK(std::string(b.parameter("encoder.2.0.weight").name()) == "encoder.2.0.weight");
  CHECK(std::string(b.head->weight.name()) == "head.weight");
  CHECK(b.parameter("head.weight").impl() == b.head->weight.impl());  // the same tensor
  CHECK(b.head->prefix() == "head.");
  CHECK(b.named_children().size() == 2);
  CHECK_THROWS_WITH_AS(b.parameter("head.nope"), doctest::Contains("no parameter 'head.nope'"), std::out_of_range);
  CHECK_THROWS_AS(b.buffer("scale"), std::out_of_range);
}

TEST_CASE("module: misuse throws naming the module and the name") {
  Rng rng(1);
  Linear lin(rng, 2, 3);
  CHECK_THROWS_WITH_AS(lin.register_parameter("weight", Tensor::zeros({1})), doctest::Contains("'weight' is already a parameter"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(lin.register_buffer("a.b", Tensor::zeros({1})), doctest::Contains("contains '.'"), std::invalid_argument);
  CHECK_THROWS_AS(lin.register_parameter("", Tensor::zeros({1})), std::invalid_argument);
  CHECK_THROWS_AS(lin.register_parameter("u", Tensor()), std::invalid_argument);
  Tensor leaf = Tensor::zeros({2, 2});
  leaf.set_requires_grad(true);
  Tensor non_leaf = leaf.transpose_last2().contiguous();
  CHECK_THROWS_WITH_AS(lin.register_parameter("nl", non_leaf), doctest::Contains("not a leaf"), std::invalid_argument);
  auto child = std::make_shared<ReLU>();
  Sequential a, c;
  a.push_back(child);
  CHECK_THROWS_WITH_AS(c.push_back(child), doctest::Contains("already registered as '0'"), std::invalid_argument);
  CHECK_THROWS_AS(a.register_module("x", std::shared_ptr<Module>()), std::invalid_argument);
  CHECK_THROWS_WITH_AS(Module("Plain").forward(Tensor::zeros({1})), doctest::Contains("Plain::forward"), std::logic_error);
}

TEST_CASE("module: train/eval and freeze/unfreeze reach every descendant") {
  Rng rng(1);
  Block b(rng);
  CHECK(b.is_training());
  b.eval();
  CHECK_FALSE(b.encoder->is_training());
  CHECK_FALSE((*b.encoder)[2].is_training());
  b.train();
  CHECK((*b.encoder)[2].is_training());
  // A child registered later takes the parent's mode.
  b.eval();
  auto late = b.register_module("late", std::make_shared<ReLU>());
  CHECK_FALSE(late->is_training());

  CHECK(b.num_parameters(/*trainable_only=*/true) == b.num_parameters());
  b.encoder->freeze();
  CHECK_FALSE(b.parameter("encoder.0.weight").requires_grad());
  CHECK_FALSE(b.parameter("encoder.2.0.weight").requires_grad());
  CHECK(b.parameter("head.weight").requires_grad());
  CHECK(b.num_parameters(true) == 1 + 2 * 4 + 2);
  CHECK(b.encoder->is_frozen());
  b.unfreeze();
  CHECK(b.num_parameters(true) == b.num_parameters());
  // A parameter registered into a frozen module is frozen too.
  b.freeze();
  CHECK_FALSE(b.register_parameter("later", Tensor::zeros({2})).requires_grad());
  CHECK_FALSE(b.buffer("running").requires_grad());
}

TEST_CASE("module: a frozen layer passes gradients to its input but gets none itself, zero_grad") {
  Rng rng(3);
  Linear frozen(rng, 4, 3), trainable(rng, 3, 2);
  frozen.freeze();
  Tensor x = Tensor::full({5, 4}, 0.5f);
  x.set_requires_grad(true);
  Tensor loss = sum_all(trainable.forward(frozen.forward(x)));
  backward(loss);
  CHECK(x.grad().defined());
  CHECK_FALSE(frozen.weight.grad().defined());
  CHECK_FALSE(frozen.bias.grad().defined());
  REQUIRE(trainable.weight.grad().defined());
  bool any_nonzero = false;
  for (int64_t i = 0; i < x.numel(); ++i) any_nonzero |= x.grad().data()[i] != 0.0f;
  CHECK(any_nonzero);
  // d sum / d bias = number of rows.
  CHECK(trainable.bias.grad().at(0) == 5.0f);
  trainable.zero_grad();
  CHECK(trainable.bias.grad().at(0) == 0.0f);
  CHECK(trainable.weight.grad().at(0) == 0.0f);
}

TEST_CASE("module: random streams are named hierarchically and are part of the module state") {
  Sequential s;
  s.emplace_back<Dropout>(0.1, Rng(5, 1));
  s.emplace_back<ReLU>();
  s.emplace_back<Dropout>(0.2, Rng(5, 2));
  auto rngs = s.named_rngs();
  REQUIRE(rngs.size() == 2);
  CHECK(rngs[0].first == "0.rng");
  CHECK(rngs[1].first == "2.rng");
  rngs[1].second->set_counter(10);
  CHECK(s.named_rng_states()[1].second.counter() == 10);
  CHECK(s.named_rng_states()[1].second.stream() == 2);
}

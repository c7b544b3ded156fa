// Define-by-run reverse-mode autograd.
//
// Writing an op (forward and backward side by side, see core/ops/*.cpp):
//
//   Tensor relu(const Tensor& x_in) {
//     Tensor x = x_in.contiguous();
//     Tensor y = Tensor::empty(x.shape());
//     relu_forward(y.data(), x.data(), x.numel());                  // a pure kernel
//     if (needs_grad(x)) {
//       attach_grad_fn(y, "relu", {x}, [x](const Tensor& dy) {       // saves x (not y: a
//         if (float* dx = grad_buffer(x))                            //  node must not capture
//           relu_backward(dx, dy.data(), x.data(), x.numel());       //  its own output, use
//       });                                                          //  y.detach() if needed)
//     }
//     return y;
//   }
//
// grad_buffer(x) returns the contiguous gradient buffer of x (shape of x, zero-filled on first
// use in a backward pass) or nullptr when x needs no gradient; backward kernels accumulate
// into it with +=. Nodes and their closures are allocated from the BufferPool, so a repeated
// training step performs no system allocation. Tensors that require no grad never touch the
// tape; a frozen module (weights without grad) still passes gradients to its inputs.
#pragma once
#include <initializer_list>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/profile.h"
#include "core/tensor.h"

namespace mf {

// --- grad mode ---
bool grad_enabled();
// RAII: disables recording inside its scope (inference, EMA updates, metrics).
class NoGradGuard {
 public:
  NoGradGuard();
  ~NoGradGuard();
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool previous_;
};

// When on, backward() checks every gradient it produces for NaN/Inf and throws a
// std::runtime_error naming the op whose backward produced it (slow; for debugging runs).
void set_anomaly_detection(bool on);
bool anomaly_detection();

template <class T>
struct Node {
  const char* op = "";
  Shape out_shape;
  // Inputs that require grad (the edges of the graph), pool-allocated.
  std::vector<std::shared_ptr<TensorImpl<T>>, PoolAllocator<std::shared_ptr<TensorImpl<T>>>> inputs;
  BasicTensor<T> grad;  // d loss / d output, contiguous, accumulated during backward
  uint64_t visit_mark = 0;
  virtual ~Node() = default;
  virtual void run_backward(const BasicTensor<T>& grad_out) = 0;
  virtual void release() = 0;  // drops the closure and what it saved
};

template <class T, class F>
struct LambdaNode final : Node<T> {
  std::optional<F> fn;
  explicit LambdaNode(F&& f) : fn(std::move(f)) {}
  void run_backward(const BasicTensor<T>& grad_out) override {
    if (!fn) throw std::logic_error(std::string("backward: the graph through '") + this->op +
                                    "' was already freed (pass retain_graph to run backward twice)");
    (*fn)(grad_out);
  }
  void release() override { fn.reset(); }
};

// True when grad mode is on and any input requires grad.
template <class... Ts>
bool needs_grad(const Ts&... ts) {
  return grad_enabled() && (... || ts.requires_grad());
}
template <class T>
bool needs_grad_list(std::initializer_list<BasicTensor<T>> ts) {
  if (!grad_enabled()) return false;
  for (const auto& t : ts)
    if (t.requires_grad()) return true;
  return false;
}

namespace detail {
template <class T>
void link_node(BasicTensor<T>& out, Node<T>* node, const std::shared_ptr<Node<T>>& sp, const char* op) {
  node->op = op;
  node->out_shape = out.shape();
  out.impl()->grad_fn = sp;
  out.impl()->requires_grad = true;
}
}  // namespace detail

// Records `backward` as the grad_fn of `out`. Inputs that do not require grad are not edges.
template <class T, class F, class Range>
void attach_grad_fn_range(BasicTensor<T>& out, const char* op, const Range& inputs, F&& backward) {
  if (prof::enabled()) prof::forward_op(op);  // core/profile.h: the op's forward time
  auto node = make_pooled<LambdaNode<T, std::decay_t<F>>>(std::forward<F>(backward));
  for (const auto& t : inputs)
    if (t.requires_grad()) node->inputs.push_back(t.impl_ptr());
  detail::link_node<T>(out, node.get(), node, op);
}
template <class T, class F>
void attach_grad_fn(BasicTensor<T>& out, const char* op, std::initializer_list<BasicTensor<T>> inputs,
                    F&& backward) {
  attach_grad_fn_range(out, op, inputs, std::forward<F>(backward));
}

// Gradient buffer of `input` for the backward pass in progress (see header comment).
template <class T>
T* grad_buffer(const BasicTensor<T>& input);

// Back-propagates from a one-element `root` (seed 1), or from any root with seed `grad_root`
// of the same shape. Frees the graph unless retain_graph.
template <class T>
void backward(const BasicTensor<T>& root, const BasicTensor<T>* grad_root = nullptr, bool retain_graph = false);

}  // namespace mf

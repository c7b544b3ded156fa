// The tape walk: topological order over grad_fn nodes, reverse accumulation, graph release.
#include "core/autograd.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace mf {

namespace {
thread_local bool t_grad_enabled = true;
bool g_anomaly = false;
thread_local uint64_t t_visit_epoch = 0;
}  // namespace

bool grad_enabled() { return t_grad_enabled; }
NoGradGuard::NoGradGuard() : previous_(t_grad_enabled) { t_grad_enabled = false; }
NoGradGuard::~NoGradGuard() { t_grad_enabled = previous_; }
void set_anomaly_detection(bool on) { g_anomaly = on; }
bool anomaly_detection() { return g_anomaly; }

template <class T>
T* grad_buffer(const BasicTensor<T>& input) {
  if (!input.defined() || !input.requires_grad()) return nullptr;
  TensorImpl<T>* impl = input.impl();
  if (impl->grad_fn) {
    Node<T>* node = impl->grad_fn.get();
    if (!node->grad.defined()) node->grad = BasicTensor<T>::zeros(impl->shape);
    return node->grad.data();
  }
  if (!impl->grad) impl->grad = BasicTensor<T>::zeros(impl->shape).impl_ptr();
  return static_cast<T*>(impl->grad->storage->data) + impl->grad->offset;
}

namespace {
template <class T>
void check_finite(const BasicTensor<T>& g, const Node<T>* producer_of_edge) {
  const T* p = g.data();
  for (int64_t i = 0; i < g.numel(); ++i)
    if (!std::isfinite(static_cast<double>(p[i])))
      throw std::runtime_error(std::string("autograd: non-finite gradient produced by the backward of '") +
                               producer_of_edge->op + "'");
}
}  // namespace

template <class T>
void backward(const BasicTensor<T>& root, const BasicTensor<T>* grad_root, bool retain_graph) {
  if (!root.defined()) throw std::invalid_argument("backward: undefined tensor");
  if (!root.requires_grad()) throw std::invalid_argument("backward: tensor does not require grad");
  if (!grad_root && root.numel() != 1) throw_shape_error("backward", "needs a one-element root or a seed gradient", root.shape());
  if (grad_root && grad_root->shape() != root.shape()) throw_shape_error("backward", "seed shape differs from root", root.shape(), grad_root->shape());

  // Leaf root: its gradient is the seed.
  T* seed = grad_buffer(root);
  if (grad_root) {
    BasicTensor<T> g = grad_root->contiguous();
    for (int64_t i = 0; i < root.numel(); ++i) seed[i] += g.data()[i];
  } else {
    seed[0] += T(1);
  }
  if (!root.grad_fn()) return;

  // Iterative DFS post-order -> topological order (reused buffers: no allocation when warm).
  thread_local std::vector<Node<T>*> order;
  thread_local std::vector<std::pair<Node<T>*, size_t>> stack;
  order.clear();
  stack.clear();
  const uint64_t mark = ++t_visit_epoch;
  Node<T>* start = root.grad_fn().get();
  start->visit_mark = mark;
  stack.push_back({start, 0});
  while (!stack.empty()) {
    auto& [node, next] = stack.back();
    if (next < node->inputs.size()) {
      TensorImpl<T>* in = node->inputs[next++].get();
      Node<T>* child = in->grad_fn.get();
      if (child && child->visit_mark != mark) {
        child->visit_mark = mark;
        stack.push_back({child, 0});
      }
    } else {
      order.push_back(node);
      stack.pop_back();
    }
  }
  // Reverse post-order: every consumer runs before its producers.
  for (size_t i = order.size(); i-- > 0;) {
    Node<T>* node = order[i];
    if (!node->grad.defined()) continue;  // no gradient reached it (e.g. unused output)
    BasicTensor<T> g = std::move(node->grad);
    node->grad = BasicTensor<T>();
    {
      const prof::Scope timed(node->op, prof::Scope::Kind::BackwardOp);  // core/profile.h (off: nothing)
      node->run_backward(g);
    }
    if (g_anomaly) {
      for (auto& in : node->inputs) {
        BasicTensor<T> t(in);
        if (in->grad_fn && in->grad_fn->grad.defined()) check_finite(in->grad_fn->grad, node);
        else if (!in->grad_fn && in->grad) check_finite(BasicTensor<T>(in->grad), node);
      }
    }
    if (!retain_graph) node->release();
  }
  order.clear();
}

template float* grad_buffer<float>(const BasicTensor<float>&);
template double* grad_buffer<double>(const BasicTensor<double>&);
template int32_t* grad_buffer<int32_t>(const BasicTensor<int32_t>&);
template void backward<float>(const BasicTensor<float>&, const BasicTensor<float>*, bool);
template void backward<double>(const BasicTensor<double>&, const BasicTensor<double>*, bool);

}  // namespace mf

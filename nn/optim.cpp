// AdamW (torch.optim.AdamW semantics) and gradient-norm clipping; see optim.h.
#include "nn/optim.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/kernels/isa.h"
#include "core/parallel.h"

namespace mf {

namespace {

// Elements per parallel chunk: a multiple of every vector width (16), so which elements take
// the scalar tail does not depend on the thread count.
constexpr int64_t kChunk = 16384;

void check_options(const AdamWOptions& o) {
  auto bad = [](const std::string& what) { throw std::invalid_argument("AdamW: " + what); };
  if (!(o.lr >= 0)) bad("lr must be >= 0, got " + std::to_string(o.lr));
  if (!(o.beta1 >= 0 && o.beta1 < 1)) bad("beta1 must be in [0, 1), got " + std::to_string(o.beta1));
  if (!(o.beta2 >= 0 && o.beta2 < 1)) bad("beta2 must be in [0, 1), got " + std::to_string(o.beta2));
  if (!(o.eps >= 0)) bad("eps must be >= 0, got " + std::to_string(o.eps));
  if (!(o.weight_decay >= 0)) bad("weight_decay must be >= 0, got " + std::to_string(o.weight_decay));
}

using AdamWKernel = void (*)(float*, float*, float*, const float*, int64_t, const AdamWConstants&);

AdamWKernel adamw_kernel_for(Isa isa) {
  return per_isa(isa, isa_scalar::adamw_update_kernel, isa_avx2::adamw_update_kernel, isa_avx512::adamw_update_kernel);
}

}  // namespace

AdamWConstants adamw_constants(const AdamWOptions& o, double weight_decay, int64_t step) {
  const double t = static_cast<double>(step);
  const double bias_correction1 = 1.0 - std::pow(o.beta1, t);
  const double bias_correction2 = 1.0 - std::pow(o.beta2, t);
  AdamWConstants c;
  c.decay = static_cast<float>(1.0 - o.lr * weight_decay);
  c.beta1 = static_cast<float>(o.beta1);
  c.one_minus_beta1 = static_cast<float>(1.0 - o.beta1);
  c.beta2 = static_cast<float>(o.beta2);
  c.one_minus_beta2 = static_cast<float>(1.0 - o.beta2);
  c.bias_correction2_sqrt = static_cast<float>(std::sqrt(bias_correction2));
  c.eps = static_cast<float>(o.eps);
  c.neg_step_size = static_cast<float>(-(o.lr / bias_correction1));
  return c;
}

void adamw_update(float* param, float* exp_avg, float* exp_avg_sq, const float* grad, int64_t n,
                  const AdamWConstants& c) {
  const AdamWKernel kernel = adamw_kernel_for(active_isa());
  const int64_t chunks = (n + kChunk - 1) / kChunk;
  // Each chunk writes its own elements only: any split over threads gives the same bits.
#pragma omp parallel for schedule(static) if (chunks > 1 && worth_parallel(n))
  for (int64_t ci = 0; ci < chunks; ++ci) {
    const int64_t begin = ci * kChunk, len = std::min(kChunk, n - begin);
    kernel(param + begin, exp_avg + begin, exp_avg_sq + begin, grad + begin, len, c);
  }
}

void adamw_update_reference(float* param, float* exp_avg, float* exp_avg_sq, const float* grad, int64_t n,
                            const AdamWConstants& c) {
  isa_scalar::adamw_update_kernel(param, exp_avg, exp_avg_sq, grad, n, c);
}

AdamW::AdamW(std::vector<NamedTensor> params, AdamWOptions options)
    : AdamW(std::vector<ParamGroup>{ParamGroup{std::move(params), -1.0}}, options) {}

AdamW::AdamW(std::vector<ParamGroup> groups, AdamWOptions options) : options_(options) {
  check_options(options_);
  for (auto& g : groups) {
    const double wd = g.weight_decay < 0 ? options_.weight_decay : g.weight_decay;
    for (auto& nt : g.params) {
      if (!nt.tensor.defined()) throw std::invalid_argument("AdamW: parameter '" + nt.name + "' is undefined");
      if (nt.tensor.grad_fn()) throw std::invalid_argument("AdamW: parameter '" + nt.name + "' is not a leaf");
      if (!nt.tensor.is_contiguous())
        throw_shape_error("AdamW", "parameter '" + nt.name + "' must be contiguous", nt.tensor.shape());
      if (find(nt.name) >= 0) throw std::invalid_argument("AdamW: parameter '" + nt.name + "' given twice");
      for (const auto& s : slots_)
        if (s.param.impl() == nt.tensor.impl())
          throw std::invalid_argument("AdamW: parameter '" + nt.name + "' is the same tensor as '" + s.name + "'");
      slots_.push_back({nt.name, nt.tensor, wd, {}});
    }
  }
}

int64_t AdamW::find(const std::string& name) const {
  for (size_t i = 0; i < slots_.size(); ++i)
    if (slots_[i].name == name) return static_cast<int64_t>(i);
  return -1;
}

void AdamW::step() {
  check_options(options_);
  for (auto& s : slots_) {
    if (!s.param.requires_grad()) continue;  // frozen
    Tensor g = s.param.grad();
    if (!g.defined()) continue;  // no gradient reached it
    AdamWParamState& st = s.state;
    if (!st.exp_avg.defined()) {
      st.exp_avg = Tensor::zeros(s.param.shape());
      st.exp_avg_sq = Tensor::zeros(s.param.shape());
    }
    st.step += 1;
    const AdamWConstants c = adamw_constants(options_, s.weight_decay, st.step);
    adamw_update(s.param.data(), st.exp_avg.data(), st.exp_avg_sq.data(), g.data(), s.param.numel(), c);
  }
  num_steps_ += 1;
}

void AdamW::zero_grad() {
  for (auto& s : slots_) s.param.zero_grad();
}

void AdamW::set_state(const std::string& name, AdamWParamState state) {
  const int64_t i = find(name);
  if (i < 0) throw std::invalid_argument("AdamW::set_state: no parameter '" + name + "' in this optimizer");
  Slot& s = slots_[static_cast<size_t>(i)];
  if (state.step < 0) throw std::invalid_argument("AdamW::set_state: '" + name + "': negative step count");
  if (state.step == 0) {
    s.state = AdamWParamState{};
    return;
  }
  for (const Tensor* t : {&state.exp_avg, &state.exp_avg_sq}) {
    if (!t->defined()) throw std::invalid_argument("AdamW::set_state: '" + name + "': moments missing");
    if (t->shape() != s.param.shape())
      throw ShapeError("AdamW::set_state: '" + name + "': moment shape " + t->shape().str() +
                       " differs from the parameter's " + s.param.shape().str());
  }
  s.state.step = state.step;
  s.state.exp_avg = state.exp_avg.contiguous().detach().clone();
  s.state.exp_avg_sq = state.exp_avg_sq.contiguous().detach().clone();
}

namespace {

constexpr int64_t kNormChunk = 4096;

// sum x[i]^2 over n elements in double, 4 interleaved partial sums combined in a fixed order.
double sum_squares(const float* x, int64_t n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int64_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const double a = x[i], b = x[i + 1], c = x[i + 2], d = x[i + 3];
    s0 += a * a;
    s1 += b * b;
    s2 += c * c;
    s3 += d * d;
  }
  for (; i < n; ++i) s0 += static_cast<double>(x[i]) * x[i];
  return (s0 + s1) + (s2 + s3);
}

// sum of squares of x[n]: fixed chunks, partial sums added in chunk order.
double sum_squares_chunked(const float* x, int64_t n, std::vector<double>& partial) {
  const int64_t chunks = (n + kNormChunk - 1) / kNormChunk;
  partial.assign(static_cast<size_t>(chunks), 0.0);
#pragma omp parallel for schedule(static) if (chunks > 1 && worth_parallel(n))
  for (int64_t ci = 0; ci < chunks; ++ci) {
    const int64_t begin = ci * kNormChunk;
    partial[static_cast<size_t>(ci)] = sum_squares(x + begin, std::min(kNormChunk, n - begin));
  }
  double s = 0;
  for (double p : partial) s += p;
  return s;
}

void scale_inplace(float* x, int64_t n, float a) {
#pragma omp parallel for schedule(static) if (worth_parallel(n))
  for (int64_t i = 0; i < n; ++i) x[i] *= a;
}

}  // namespace

double grad_norm(const std::vector<Tensor>& params) {
  thread_local std::vector<double> partial;  // reused: no allocation per step once warm
  double total = 0;
  for (const auto& p : params) {
    Tensor g = p.defined() ? p.grad() : Tensor();
    if (!g.defined()) continue;
    total += sum_squares_chunked(g.data(), g.numel(), partial);
  }
  return std::sqrt(total);
}

double clip_grad_norm(const std::vector<Tensor>& params, double max_norm) {
  const double norm = grad_norm(params);
  if (!(max_norm > 0) || !std::isfinite(norm)) return norm;
  // torch: clip_coef = max_norm / (total_norm + 1e-6), clamped to 1, grads multiplied by it.
  const double coef = max_norm / (norm + 1e-6);
  if (coef >= 1.0) return norm;
  const float a = static_cast<float>(coef);
  for (const auto& p : params) {
    Tensor g = p.defined() ? p.grad() : Tensor();
    if (g.defined()) scale_inplace(g.data(), g.numel(), a);
  }
  return norm;
}

double clip_grad_norm(const std::vector<NamedTensor>& params, double max_norm) {
  std::vector<Tensor> ts;
  ts.reserve(params.size());
  for (const auto& nt : params) ts.push_back(nt.tensor);
  return clip_grad_norm(ts, max_norm);
}

}  // namespace mf

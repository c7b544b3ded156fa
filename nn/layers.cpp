// Layers over the core ops and PyTorch-default initialisation (see layers.h).
#include "nn/layers.h"

#include <limits>
#include <stdexcept>
#include <string>

#include "core/ops/conv.h"
#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/nn.h"
#include "core/parallel.h"

namespace mf {

// --- initialisation ---

void uniform_(Tensor& t, Rng& rng, double lo, double hi) {
  if (!t.is_contiguous()) throw_shape_error("uniform_", "needs a contiguous tensor", t.shape());
  if (!(lo < hi)) throw std::invalid_argument("uniform_: need lo < hi, got [" + std::to_string(lo) + ", " + std::to_string(hi) + ")");
  float* p = t.data();
  const int64_t n = t.numel();
  const uint64_t base = rng.counter();
  const float top = std::nextafter(static_cast<float>(hi), static_cast<float>(lo));
  // Computed in double, rounded to float once; the rounding could reach hi, so clamp below it.
#pragma omp parallel for schedule(static) if (worth_parallel(n))
  for (int64_t i = 0; i < n; ++i) {
    const float v = static_cast<float>(lo + (hi - lo) * static_cast<double>(rng.uniform_at(base + static_cast<uint64_t>(i))));
    p[i] = v < top ? v : top;
  }
  rng.set_counter(base + static_cast<uint64_t>(n));
}

void normal_(Tensor& t, Rng& rng, double mean, double std) {
  if (!t.is_contiguous()) throw_shape_error("normal_", "needs a contiguous tensor", t.shape());
  if (!(std >= 0)) throw std::invalid_argument("normal_: std must be >= 0, got " + std::to_string(std));
  float* p = t.data();
  const int64_t n = t.numel();
  const uint64_t base = rng.counter();
#pragma omp parallel for schedule(static) if (worth_parallel(n))
  for (int64_t i = 0; i < n; ++i) {
    const uint64_t c = base + 4 * static_cast<uint64_t>(i);
    // Two 53-bit uniforms from four 32-bit draws; u1 in (0, 1].
    const uint64_t a = (static_cast<uint64_t>(rng.u32_at(c)) << 21) ^ (rng.u32_at(c + 1) >> 11);
    const uint64_t b = (static_cast<uint64_t>(rng.u32_at(c + 2)) << 21) ^ (rng.u32_at(c + 3) >> 11);
    const double u1 = (static_cast<double>(a & ((uint64_t{1} << 53) - 1)) + 1.0) * (1.0 / 9007199254740992.0);
    const double u2 = static_cast<double>(b & ((uint64_t{1} << 53) - 1)) * (1.0 / 9007199254740992.0);
    p[i] = static_cast<float>(mean + std * std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2));
  }
  rng.set_counter(base + 4 * static_cast<uint64_t>(n));
}

int64_t fan_in_of(const Shape& s) {
  if (s.ndim < 2) throw_shape_error("fan_in_of", "needs a weight with at least 2 dims [out, in, ...]", s);
  int64_t f = 1;
  for (int i = 1; i < s.ndim; ++i) f *= s[i];
  return f;
}

double kaiming_uniform_bound(int64_t fan_in, double a) {
  if (fan_in <= 0) throw std::invalid_argument("kaiming_uniform_bound: fan_in must be > 0, got " + std::to_string(fan_in));
  const double gain = std::sqrt(2.0 / (1.0 + a * a));
  return gain * std::sqrt(3.0 / static_cast<double>(fan_in));
}

void kaiming_uniform_(Tensor& weight, Rng& rng, double a) {
  const double bound = kaiming_uniform_bound(fan_in_of(weight.shape()), a);
  uniform_(weight, rng, -bound, bound);
}

// --- Linear ---

namespace {
void check_positive(const char* layer, const char* what, int64_t v) {
  if (v <= 0) throw std::invalid_argument(std::string(layer) + ": " + what + " must be > 0, got " + std::to_string(v));
}
}  // namespace

Linear::Linear(Rng& rng, int64_t in, int64_t out, bool with_bias)
    : Module("Linear"), in_features(in), out_features(out) {
  check_positive("Linear", "in_features", in);
  check_positive("Linear", "out_features", out);
  Tensor w = Tensor::empty({out, in});
  kaiming_uniform_(w, rng);
  weight = register_parameter("weight", w);
  if (with_bias) {
    Tensor b = Tensor::empty({out});
    const double bound = 1.0 / std::sqrt(static_cast<double>(in));
    uniform_(b, rng, -bound, bound);
    bias = register_parameter("bias", b);
  }
}

Tensor Linear::forward(const Tensor& x) {
  if (x.ndim() < 1 || x.size(-1) != in_features)
    throw ShapeError("Linear(" + std::to_string(in_features) + ", " + std::to_string(out_features) +
                     ")" + (prefix().empty() ? "" : " '" + prefix().substr(0, prefix().size() - 1) + "'") +
                     ": input " + x.shape().str() + " must end in " + std::to_string(in_features));
  return linear(x, weight, bias);
}

// --- Conv1d ---

Conv1d::Conv1d(Rng& rng, int64_t in, int64_t out, int64_t k, int64_t s, int64_t p, int64_t d, bool with_bias)
    : Module("Conv1d"), in_channels(in), out_channels(out), kernel_size(k), stride(s), padding(p), dilation(d) {
  check_positive("Conv1d", "in_channels", in);
  check_positive("Conv1d", "out_channels", out);
  check_positive("Conv1d", "kernel_size", k);
  check_positive("Conv1d", "stride", s);
  check_positive("Conv1d", "dilation", d);
  if (p < 0) throw std::invalid_argument("Conv1d: padding must be >= 0, got " + std::to_string(p));
  Tensor w = Tensor::empty({out, in, k});
  kaiming_uniform_(w, rng);
  weight = register_parameter("weight", w);
  if (with_bias) {
    Tensor b = Tensor::empty({out});
    const double bound = 1.0 / std::sqrt(static_cast<double>(in * k));
    uniform_(b, rng, -bound, bound);
    bias = register_parameter("bias", b);
  }
}

Tensor Conv1d::forward(const Tensor& x) {
  if (x.ndim() != 3 || x.size(1) != in_channels)
    throw ShapeError("Conv1d(" + std::to_string(in_channels) + ", " + std::to_string(out_channels) + ", " +
                     std::to_string(kernel_size) + ")" +
                     (prefix().empty() ? "" : " '" + prefix().substr(0, prefix().size() - 1) + "'") + ": input " +
                     x.shape().str() + " must be [N, " + std::to_string(in_channels) + ", T]");
  return conv1d(x, weight, bias, stride, padding, dilation);
}

// --- activations, upsampling ---

Tensor ReLU::forward(const Tensor& x) { return relu(x); }
Tensor GELU::forward(const Tensor& x) { return gelu(x); }
Tensor SiLU::forward(const Tensor& x) { return silu(x); }

Upsample::Upsample(int64_t scale_factor) : Module("Upsample") {
  if (scale_factor != 2)
    throw std::invalid_argument("Upsample: only scale_factor 2 (nearest) is implemented, got " + std::to_string(scale_factor));
}
Tensor Upsample::forward(const Tensor& x) { return upsample_nearest_x2(x); }

// --- LayerNorm ---

LayerNorm::LayerNorm(int64_t d, double e, bool affine) : Module("LayerNorm"), dim(d), eps(e) {
  check_positive("LayerNorm", "normalized_dim", d);
  if (!(e > 0)) throw std::invalid_argument("LayerNorm: eps must be > 0, got " + std::to_string(e));
  if (affine) {
    weight = register_parameter("weight", Tensor::full({d}, 1.0f));
    bias = register_parameter("bias", Tensor::zeros({d}));
  }
}

Tensor LayerNorm::forward(const Tensor& x) {
  if (x.ndim() < 1 || x.size(-1) != dim)
    throw ShapeError("LayerNorm(" + std::to_string(dim) + "): input " + x.shape().str() + " must end in " +
                     std::to_string(dim));
  return layer_norm(x, weight, bias, eps);
}

// --- Dropout ---

Dropout::Dropout(double prob, Rng rng) : Module("Dropout"), p(prob) {
  if (!(prob >= 0 && prob <= 1)) throw std::invalid_argument("Dropout: p must be in [0, 1], got " + std::to_string(prob));
  rng_ = &register_rng("rng", rng);
}

Tensor Dropout::forward(const Tensor& x) {
  if (!is_training() || p == 0) return x;
  const uint64_t base = rng_->counter();
  rng_->set_counter(base + static_cast<uint64_t>(x.numel()));
  return dropout(x, p, *rng_, base, true);
}

// --- Embedding ---

Embedding::Embedding(Rng& rng, int64_t v, int64_t d) : Module("Embedding"), num_embeddings(v), embedding_dim(d) {
  check_positive("Embedding", "num_embeddings", v);
  check_positive("Embedding", "embedding_dim", d);
  Tensor w = Tensor::empty({v, d});
  normal_(w, rng, 0.0, 1.0);
  weight = register_parameter("weight", w);
}

Tensor Embedding::forward(const IndexTensor& ids) { return embedding(weight, ids); }
Tensor Embedding::forward(const Tensor&) {
  throw std::logic_error("Embedding::forward: takes token ids (IndexTensor), not a float tensor");
}

// --- Sequential ---

Sequential::Sequential(std::vector<std::shared_ptr<Module>> layers) : Module("Sequential") {
  for (auto& l : layers) push_back(std::move(l));
}

void Sequential::push_back(std::shared_ptr<Module> layer) {
  register_module(std::to_string(layers_.size()), layer);
  layers_.push_back(std::move(layer));
}

Tensor Sequential::forward(const Tensor& x) {
  Tensor h = x;
  for (auto& l : layers_) h = l->forward(h);
  return h;
}

}  // namespace mf

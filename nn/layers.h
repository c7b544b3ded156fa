// Layers: thin Modules over the core ops, with PyTorch's parameter names, shapes and default
// initialisation (in distribution; the numbers come from an explicit mf::Rng, drawn weight
// first then bias, as torch draws them).
//
//   Linear(in, out)            weight [out, in], bias [out]      y = x W^T + b        (core/ops/linalg.h)
//   Conv1d(in, out, k, s, p, d) weight [out, in, k], bias [out]  torch conv1d         (core/ops/conv.h)
//     both: weight ~ kaiming_uniform(a = sqrt 5) = U(-1/sqrt(fan_in), 1/sqrt(fan_in)),
//           bias ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)),  fan_in = in (Linear), in*k (Conv1d)
//   Embedding(V, D)            weight [V, D] ~ N(0, 1)                                 (core/ops/nn.h)
//   LayerNorm(D)               weight [D] = 1, bias [D] = 0, eps 1e-5                  (core/ops/nn.h)
//   ReLU, GELU (erf form), SiLU, Upsample (nearest x2), Dropout(p) (inverted; identity in eval)
//   Sequential                 children "0", "1", ...; forward chains them
// Not here: model-specific blocks (ResNet1D, encoders: vq/), parameter sharing.
#pragma once
#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "core/rng.h"
#include "nn/module.h"

namespace mf {

// --- initialisation (draws from `rng`, advancing it by t.numel() draws or more) ---

// t[i] ~ U[lo, hi), drawn from counters rng.counter() + i (parallel, any thread count alike).
void uniform_(Tensor& t, Rng& rng, double lo, double hi);
// t[i] ~ N(mean, std^2) (Box–Muller on counters rng.counter() + 4i .. + 4i + 3).
void normal_(Tensor& t, Rng& rng, double mean, double std);
// fan_in of a weight [out, in, k...]: in * prod(k...). Throws for fewer than 2 dims.
int64_t fan_in_of(const Shape& weight_shape);
// torch.nn.init.kaiming_uniform_ bound: gain * sqrt(3 / fan_in), gain = sqrt(2 / (1 + a^2))
// (leaky_relu). With a = sqrt(5) this is 1 / sqrt(fan_in).
double kaiming_uniform_bound(int64_t fan_in, double a);
void kaiming_uniform_(Tensor& weight, Rng& rng, double a = std::sqrt(5.0));

// --- layers ---

class Linear : public Module {
 public:
  Linear(Rng& rng, int64_t in_features, int64_t out_features, bool bias = true);
  // x [..., in] -> [..., out]
  Tensor forward(const Tensor& x) override;
  int64_t in_features, out_features;
  Tensor weight;  // [out, in]
  Tensor bias;    // [out], undefined without bias
};

class Conv1d : public Module {
 public:
  Conv1d(Rng& rng, int64_t in_channels, int64_t out_channels, int64_t kernel_size, int64_t stride = 1,
         int64_t padding = 0, int64_t dilation = 1, bool bias = true);
  // x [N, in, T] -> [N, out, T_out]
  Tensor forward(const Tensor& x) override;
  int64_t in_channels, out_channels, kernel_size, stride, padding, dilation;
  Tensor weight;  // [out, in, kernel]
  Tensor bias;    // [out], undefined without bias
};

class ReLU : public Module {
 public:
  ReLU() : Module("ReLU") {}
  Tensor forward(const Tensor& x) override;
};

// GELU with the exact erf form (torch.nn.GELU() default).
class GELU : public Module {
 public:
  GELU() : Module("GELU") {}
  Tensor forward(const Tensor& x) override;
};

class SiLU : public Module {
 public:
  SiLU() : Module("SiLU") {}
  Tensor forward(const Tensor& x) override;
};

// torch.nn.Upsample(scale_factor=2, mode='nearest') on [N, C, T]; other factors throw.
class Upsample : public Module {
 public:
  explicit Upsample(int64_t scale_factor = 2);
  Tensor forward(const Tensor& x) override;
};

class LayerNorm : public Module {
 public:
  explicit LayerNorm(int64_t normalized_dim, double eps = 1e-5, bool elementwise_affine = true);
  // x [..., D] -> [..., D]
  Tensor forward(const Tensor& x) override;
  int64_t dim;
  double eps;
  Tensor weight;  // [D] (gamma), undefined without affine
  Tensor bias;    // [D] (beta)
};

// Inverted dropout. Its mask stream is the registered random stream "rng" (saved in
// checkpoints), advanced by x.numel() per training-mode forward; identity in eval mode.
class Dropout : public Module {
 public:
  Dropout(double p, Rng rng);
  Tensor forward(const Tensor& x) override;
  double p;

 private:
  Rng* rng_;
};

class Embedding : public Module {
 public:
  Embedding(Rng& rng, int64_t num_embeddings, int64_t embedding_dim);
  // ids [...] -> [..., D]
  Tensor forward(const IndexTensor& ids);
  Tensor forward(const Tensor& x) override;  // throws: Embedding takes ids
  int64_t num_embeddings, embedding_dim;
  Tensor weight;  // [V, D]
};

class Sequential : public Module {
 public:
  Sequential() : Module("Sequential") {}
  explicit Sequential(std::vector<std::shared_ptr<Module>> layers);
  // Appends a layer named by its index ("0", "1", ...).
  void push_back(std::shared_ptr<Module> layer);
  template <class M, class... Args>
  std::shared_ptr<M> emplace_back(Args&&... args) {
    auto m = std::make_shared<M>(std::forward<Args>(args)...);
    push_back(m);
    return m;
  }
  Tensor forward(const Tensor& x) override;
  size_t size() const { return layers_.size(); }
  Module& operator[](size_t i) const { return *layers_.at(i); }

 private:
  std::vector<std::shared_ptr<Module>> layers_;
};

}  // namespace mf

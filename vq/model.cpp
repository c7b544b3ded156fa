// The VQ-VAE tokenizer: modules and quantizer kernels (see model.h).
#include "vq/model.h"

#include <omp.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "core/autograd.h"
#include "core/error.h"
#include "core/kernels/gemm.h"
#include "core/ops/elementwise.h"
#include "core/ops/loss.h"
#include "core/parallel.h"

namespace mf::vq {

// --- kernels ---

void nearest_codes(int32_t* idx, const float* x, const float* codebook, int64_t rows, int64_t K, int64_t C,
                   float* scratch) {
  float* dots = scratch;              // [rows, K] x_i . c_k
  float* norms = scratch + rows * K;  // [K] |c_k|^2
  gemm(false, true, rows, K, C, 1.0f, x, C, codebook, C, 0.0f, dots, K);
  for (int64_t k = 0; k < K; ++k) {
    float s = 0;
    for (int64_t c = 0; c < C; ++c) s += codebook[k * C + c] * codebook[k * C + c];
    norms[k] = s;
  }
#pragma omp parallel for schedule(static) if (worth_parallel(rows * K))
  for (int64_t i = 0; i < rows; ++i) {
    const float* d = dots + i * K;
    float best = std::numeric_limits<float>::infinity();
    int32_t best_k = 0;
    for (int64_t k = 0; k < K; ++k) {
      const float dist = norms[k] - 2.0f * d[k];
      if (dist < best) {
        best = dist;
        best_k = static_cast<int32_t>(k);
      }
    }
    idx[i] = best_k;
  }
}

void nearest_codes_reference(int32_t* idx, const float* x, const float* codebook, int64_t rows, int64_t K, int64_t C) {
  for (int64_t i = 0; i < rows; ++i) {
    double best = std::numeric_limits<double>::infinity();
    int32_t best_k = 0;
    for (int64_t k = 0; k < K; ++k) {
      double s = 0;
      for (int64_t c = 0; c < C; ++c) {
        const double diff = double(x[i * C + c]) - double(codebook[k * C + c]);
        s += diff * diff;
      }
      if (s < best) {
        best = s;
        best_k = static_cast<int32_t>(k);
      }
    }
    idx[i] = best_k;
  }
}

void ema_reset_update(float* codebook, float* code_sum, float* code_count, float* batch_count, const float* x,
                      const int32_t* idx, const float* code_rand, int64_t rows, int64_t K, int64_t C, float mu) {
  // batch sums go into the codebook buffer first (it is overwritten below anyway)
  float* batch_sum = codebook;  // [K, C]
  for (int64_t i = 0; i < K * C; ++i) batch_sum[i] = 0;
  for (int64_t k = 0; k < K; ++k) batch_count[k] = 0;
  for (int64_t i = 0; i < rows; ++i) {
    const int64_t k = idx[i];
    batch_count[k] += 1;
    for (int64_t c = 0; c < C; ++c) batch_sum[k * C + c] += x[i * C + c];
  }
  const float one_minus_mu = 1.0f - mu;
  for (int64_t k = 0; k < K; ++k) {
    code_count[k] = mu * code_count[k] + one_minus_mu * batch_count[k];
    const bool used = code_count[k] >= 1.0f;
    for (int64_t c = 0; c < C; ++c) {
      const int64_t j = k * C + c;
      code_sum[j] = mu * code_sum[j] + one_minus_mu * batch_sum[j];
      codebook[j] = used ? code_sum[j] / code_count[k] : code_rand[j];
    }
  }
}

void tile_codes(float* out, const float* x, int64_t rows, int64_t K, int64_t C, Rng& rng) {
  if (rows >= K) {
    for (int64_t i = 0; i < K * C; ++i) out[i] = x[i];
    return;
  }
  const double std = 0.01 / std::sqrt(static_cast<double>(C));
  for (int64_t k = 0; k < K; ++k)
    for (int64_t c = 0; c < C; ++c)
      out[k * C + c] = x[(k % rows) * C + c] + static_cast<float>(rng.normal() * std);
}

double code_perplexity(const float* batch_count, int64_t K) {
  double total = 0;
  for (int64_t k = 0; k < K; ++k) total += batch_count[k];
  if (total <= 0) return 0;
  double h = 0;
  for (int64_t k = 0; k < K; ++k) {
    const double p = batch_count[k] / total;
    h -= p * std::log(p + 1e-7);
  }
  return std::exp(h);
}

// --- modules ---

ResConv1DBlock::ResConv1DBlock(Rng& rng, int64_t width, int64_t dilation) : Module("ResConv1DBlock") {
  conv1 = register_module("conv1", std::make_shared<Conv1d>(rng, width, width, 3, 1, dilation, dilation));
  conv2 = register_module("conv2", std::make_shared<Conv1d>(rng, width, width, 1, 1, 0, 1));
}

Tensor ResConv1DBlock::forward(const Tensor& x) {
  return add(x, conv2->forward(relu(conv1->forward(relu(x)))));
}

Resnet1D::Resnet1D(Rng& rng, int64_t width, int64_t depth, int64_t dilation_growth) : Module("Resnet1D") {
  model = register_module("model", std::make_shared<Sequential>());
  // T2M-GPT builds blocks with dilation growth^0 .. growth^(depth-1), then reverses the list;
  // draws follow that construction order, so the parameters of block "0" are drawn last.
  std::vector<std::shared_ptr<Module>> blocks;
  for (int64_t i = 0; i < depth; ++i) {
    int64_t d = 1;
    for (int64_t j = 0; j < i; ++j) d *= dilation_growth;
    blocks.push_back(std::make_shared<ResConv1DBlock>(rng, width, d));
  }
  for (int64_t i = depth - 1; i >= 0; --i) model->push_back(blocks[i]);
}

Tensor Resnet1D::forward(const Tensor& x) { return model->forward(x); }

VqEncoder::VqEncoder(Rng& rng, const VqArch& a) : Module("VqEncoder") {
  model = register_module("model", std::make_shared<Sequential>());
  model->emplace_back<Conv1d>(rng, a.input_dim, a.width, 3, 1, 1);
  model->emplace_back<ReLU>();
  for (int64_t i = 0; i < a.down_t; ++i) {
    auto block = std::make_shared<Sequential>();
    block->emplace_back<Conv1d>(rng, a.width, a.width, 2 * a.stride_t, a.stride_t, a.stride_t / 2);
    block->emplace_back<Resnet1D>(rng, a.width, a.depth, a.dilation_growth);
    model->push_back(block);
  }
  model->emplace_back<Conv1d>(rng, a.width, a.code_dim, 3, 1, 1);
}

Tensor VqEncoder::forward(const Tensor& x) { return model->forward(x); }

VqDecoder::VqDecoder(Rng& rng, const VqArch& a) : Module("VqDecoder") {
  model = register_module("model", std::make_shared<Sequential>());
  model->emplace_back<Conv1d>(rng, a.code_dim, a.width, 3, 1, 1);
  model->emplace_back<ReLU>();
  for (int64_t i = 0; i < a.down_t; ++i) {
    auto block = std::make_shared<Sequential>();
    block->emplace_back<Resnet1D>(rng, a.width, a.depth, a.dilation_growth);
    block->emplace_back<Upsample>(2);
    block->emplace_back<Conv1d>(rng, a.width, a.width, 3, 1, 1);
    model->push_back(block);
  }
  model->emplace_back<Conv1d>(rng, a.width, a.width, 3, 1, 1);
  model->emplace_back<ReLU>();
  model->emplace_back<Conv1d>(rng, a.width, a.input_dim, 3, 1, 1);
}

Tensor VqDecoder::forward(const Tensor& z) { return model->forward(z); }

QuantizeEMAReset::QuantizeEMAReset(int64_t K, int64_t C, double m, Rng noise_rng)
    : Module("QuantizeEMAReset"), nb_code(K), code_dim(C), mu(m) {
  codebook = register_buffer("codebook", Tensor::zeros({K, C}));
  code_sum = register_buffer("code_sum", Tensor::zeros({K, C}));
  code_count = register_buffer("code_count", Tensor::zeros({K}));
  initialised_ = register_buffer("initialised", Tensor::zeros({1}));
  rng_ = &register_rng("rng", noise_rng);
}

void QuantizeEMAReset::set_codebook(const Tensor& cb) {
  if (cb.shape() != codebook.shape())
    throw_shape_error("QuantizeEMAReset::set_codebook", "codebook " + codebook.shape().str(), cb.shape());
  codebook.copy_from_(cb.contiguous());
  code_sum.copy_from_(codebook);
  code_count.fill_(1.0f);
  initialised_.fill_(1.0f);
}

void QuantizeEMAReset::init_codebook(const float* x, int64_t rows) {
  tile_codes(codebook.data(), x, rows, nb_code, code_dim, *rng_);
  code_sum.copy_from_(codebook);
  code_count.fill_(1.0f);
  initialised_.fill_(1.0f);
}

void QuantizeEMAReset::ema_update(const float* x, const int32_t* idx, int64_t rows, float* batch_count) {
  Tensor code_rand = Tensor::empty({nb_code, code_dim});
  tile_codes(code_rand.data(), x, rows, nb_code, code_dim, *rng_);
  ema_reset_update(codebook.data(), code_sum.data(), code_count.data(), batch_count, x, idx, code_rand.data(), rows,
                   nb_code, code_dim, static_cast<float>(mu));
}

QuantizeResult QuantizeEMAReset::quantize(const Tensor& z) {
  if (z.ndim() != 3 || z.size(1) != code_dim)
    throw_shape_error("QuantizeEMAReset::quantize", "z [N, " + std::to_string(code_dim) + ", T]", z.shape());
  const int64_t N = z.size(0), Tq = z.size(2), rows = N * Tq, K = nb_code, C = code_dim;
  Tensor x = z.transpose_last2().contiguous().reshape({rows, C});  // [N T', C], keeps the grad path
  Tensor xd = x.detach();
  const bool train = is_training() && grad_enabled();
  const bool update = train && !defer_update;
  if (train && defer_update && !initialised())
    throw std::logic_error("QuantizeEMAReset::quantize: defer_update with an uninitialised codebook (call init_codebook first)");
  if (update && !initialised()) init_codebook(xd.data(), rows);  // T2M-GPT init_codebook
  QuantizeResult r;
  r.rows = xd;
  r.codes = IndexTensor::empty({N, Tq});
  {
    Tensor scratch = Tensor::empty({rows + 1, K});
    nearest_codes(r.codes.data(), xd.data(), codebook.data(), rows, K, C, scratch.data());
  }
  Tensor e = Tensor::empty({rows, C});  // sg[e_idx], from the codebook before the update
  const int32_t* idx = r.codes.data();
  for (int64_t i = 0; i < rows; ++i)
    std::copy(codebook.data() + idx[i] * C, codebook.data() + (idx[i] + 1) * C, e.data() + i * C);
  Tensor batch_count = Tensor::zeros({K});
  if (update) {
    ema_update(xd.data(), idx, rows, batch_count.data());
  } else {
    for (int64_t i = 0; i < rows; ++i) batch_count.data()[idx[i]] += 1;
  }
  r.perplexity = code_perplexity(batch_count.data(), K);
  for (int64_t k = 0; k < K; ++k) r.codes_used += batch_count.data()[k] > 0;
  r.commit_loss = mse_loss(x, e);
  Tensor st = add(x, sub(e, xd));  // x + sg[e - x]
  r.quantized = st.reshape({N, Tq, C}).transpose_last2().contiguous();
  return r;
}

Tensor QuantizeEMAReset::dequantize(const IndexTensor& codes_in) const {
  IndexTensor codes = codes_in.contiguous();
  if (codes.ndim() != 2) throw_shape_error("QuantizeEMAReset::dequantize", "codes [N, T']", codes.shape());
  const int64_t N = codes.size(0), Tq = codes.size(1), C = code_dim;
  Tensor out = Tensor::empty({N, C, Tq});
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < Tq; ++t) {
      const int32_t k = codes.data()[n * Tq + t];
      if (k < 0 || k >= nb_code)
        throw std::invalid_argument("QuantizeEMAReset::dequantize: code " + std::to_string(k) + " at [" +
                                    std::to_string(n) + ", " + std::to_string(t) + "] outside [0, " +
                                    std::to_string(nb_code) + ")");
      for (int64_t c = 0; c < C; ++c) out.data()[(n * C + c) * Tq + t] = codebook.data()[k * C + c];
    }
  return out;
}

VqVae::VqVae(const VqArch& a, uint64_t seed) : Module("VqVae"), arch(a) {
  arch.validate("VqVae");
  if (arch.input_dim < 1) throw std::invalid_argument("VqVae: arch.input_dim must be >= 1 (the feature width)");
  Rng rng(seed);
  encoder = register_module("encoder", std::make_shared<VqEncoder>(rng, arch));
  quantizer = register_module("quantizer", std::make_shared<QuantizeEMAReset>(arch.nb_code, arch.code_dim, 0.99, Rng(seed, 1)));
  decoder = register_module("decoder", std::make_shared<VqDecoder>(rng, arch));
}

static void check_input(const Tensor& x, const VqArch& arch, const char* fn) {
  const int64_t f = arch.downsample_factor();
  if (x.ndim() != 3 || x.size(1) != arch.input_dim || x.size(2) < f || x.size(2) % f)
    throw_shape_error(fn, "x [N, " + std::to_string(arch.input_dim) + ", T] with T a multiple of " + std::to_string(f),
                      x.shape());
}

VqForward VqVae::forward_vq(const Tensor& x) {
  check_input(x, arch, "VqVae::forward_vq");
  VqForward out;
  out.latent = encoder->forward(x);
  out.q = quantizer->quantize(out.latent);
  out.reconstruction = decoder->forward(out.q.quantized);
  return out;
}

IndexTensor VqVae::encode(const Tensor& x) {
  check_input(x, arch, "VqVae::encode");
  NoGradGuard ng;
  return quantize_latent(encoder->forward(x));
}

Tensor VqVae::encode_latent(const Tensor& x) {
  check_input(x, arch, "VqVae::encode_latent");
  NoGradGuard ng;
  return encoder->forward(x);
}

IndexTensor VqVae::quantize_latent(const Tensor& z) {
  if (z.ndim() != 3 || z.size(1) != arch.code_dim)
    throw_shape_error("VqVae::quantize_latent", "z [N, " + std::to_string(arch.code_dim) + ", T']", z.shape());
  NoGradGuard ng;
  const int64_t N = z.size(0), Tq = z.size(2), rows = N * Tq, K = arch.nb_code, C = arch.code_dim;
  Tensor rowsx = z.transpose_last2().contiguous();
  IndexTensor codes = IndexTensor::empty({N, Tq});
  Tensor scratch = Tensor::empty({rows + 1, K});
  nearest_codes(codes.data(), rowsx.data(), quantizer->codebook.data(), rows, K, C, scratch.data());
  return codes;
}

Tensor VqVae::decode(const IndexTensor& codes) {
  NoGradGuard ng;
  return decoder->forward(quantizer->dequantize(codes));
}

}  // namespace mf::vq

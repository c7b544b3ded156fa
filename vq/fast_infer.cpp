// Graph-free batch-1 tokenizer inference (see fast_infer.h).
#include "vq/fast_infer.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include "core/error.h"
#include "core/kernels/gemm.h"
#include "core/kernels/time_major_rows.h"

namespace mf::vq {

namespace {

template <class M>
const M& child_as(const Module& m, const char* what) {
  const M* p = dynamic_cast<const M*>(&m);
  if (!p) throw std::invalid_argument(std::string("FastTokenizer: ") + what + " is a " + m.type_name() + ", not the T2M-GPT layout");
  return *p;
}

}  // namespace

void FastTokenizer::Buffer::shape(int64_t t, int64_t c) {
  T = t;
  C = c;
  const size_t need = static_cast<size_t>((t + 2 * kPad) * c);
  if (data.size() < need) data.resize(need);
  std::fill(data.begin(), data.begin() + kPad * c, 0.0f);
  std::fill(data.begin() + (kPad + t) * c, data.begin() + (2 * kPad + t) * c, 0.0f);
}

FastTokenizer::Conv FastTokenizer::take_conv(const Module& m) {
  const Conv1d& c = child_as<Conv1d>(m, "a conv layer");
  Conv cv;
  cv.cin = c.in_channels;
  cv.cout = c.out_channels;
  cv.k = c.kernel_size;
  cv.stride = c.stride;
  cv.pad = c.padding;
  cv.dil = c.dilation;
  if (cv.pad > kPad || (cv.dil > 1 && cv.stride != 1))
    throw std::invalid_argument("FastTokenizer: conv padding " + std::to_string(cv.pad) + " / dilation " +
                                std::to_string(cv.dil) + " with stride " + std::to_string(cv.stride) + " unsupported");
  const Tensor w = c.weight.contiguous();  // [cout, cin, k]
  cv.wt.resize(static_cast<size_t>(cv.k * cv.cin * cv.cout));
  for (int64_t o = 0; o < cv.cout; ++o)
    for (int64_t ci = 0; ci < cv.cin; ++ci)
      for (int64_t j = 0; j < cv.k; ++j) cv.wt[(j * cv.cin + ci) * cv.cout + o] = w.data()[(o * cv.cin + ci) * cv.k + j];
  cv.bias.assign(static_cast<size_t>(cv.cout), 0.0f);
  if (c.bias.defined()) std::copy(c.bias.data(), c.bias.data() + cv.cout, cv.bias.begin());
  return cv;
}

FastTokenizer::FastTokenizer(const VqVae& model)
    : D_(model.arch.input_dim), K_(model.arch.nb_code), C_(model.arch.code_dim),
      factor_(model.arch.downsample_factor()) {
  auto take_blocks = [](const Module& m) {
    const Resnet1D& r = child_as<Resnet1D>(m, "a resnet");
    std::vector<Block> blocks;
    for (size_t i = 0; i < r.model->size(); ++i) {
      const ResConv1DBlock& b = child_as<ResConv1DBlock>((*r.model)[i], "a res block");
      blocks.push_back({take_conv(*b.conv1), take_conv(*b.conv2)});
    }
    return blocks;
  };
  const Sequential& enc = *model.encoder->model;
  const int64_t down_t = model.arch.down_t;
  enc_in_ = take_conv(enc[0]);
  for (int64_t s = 0; s < down_t; ++s) {
    const Sequential& st = child_as<Sequential>(enc[2 + s], "an encoder stage");
    enc_stages_.push_back({take_conv(st[0]), take_blocks(st[1])});
  }
  enc_out_ = take_conv(enc[2 + down_t]);
  const Sequential& dec = *model.decoder->model;
  dec_in_ = take_conv(dec[0]);
  for (int64_t s = 0; s < down_t; ++s) {
    const Sequential& st = child_as<Sequential>(dec[2 + s], "a decoder stage");
    child_as<Upsample>(st[1], "the decoder upsampling");
    dec_stages_.push_back({take_conv(st[2]), take_blocks(st[0])});
  }
  dec_mid_ = take_conv(dec[2 + down_t]);
  dec_out_ = take_conv(dec[4 + down_t]);
  const Tensor cb = model.quantizer->codebook.contiguous();
  codebook_.assign(cb.data(), cb.data() + cb.numel());
}

void FastTokenizer::conv(const Conv& cv, Buffer& in, Buffer& out, bool relu, bool accumulate) {
  const int64_t t_out = (in.T + 2 * cv.pad - cv.dil * (cv.k - 1) - 1) / cv.stride + 1;
  if (!accumulate) out.shape(t_out, cv.cout);
  else if (out.T != t_out || out.C != cv.cout)
    throw std::logic_error("FastTokenizer: residual shapes differ");  // internal invariant
  const SgemmIsaKernels& kern = sgemm_isa_kernels();
  const float* x = in.rows();
  if (cv.dil == 1) {
    // row t of the unfolded input = k cin consecutive floats from row s t - pad
    kern.direct(false, t_out, cv.cout, cv.k * cv.cin, 1.0f, x - cv.pad * cv.cin, cv.stride * cv.cin, cv.wt.data(),
                cv.cout, accumulate ? 1.0f : 0.0f, out.rows(), cv.cout, cv.bias.data(), relu ? 1 : 0);
    return;
  }
  for (int64_t j = 0; j < cv.k; ++j) {  // tap j reads rows t + j d - pad (stride 1)
    const bool first = j == 0, last = j == cv.k - 1;
    kern.direct(false, t_out, cv.cout, cv.cin, 1.0f, x + (j * cv.dil - cv.pad) * cv.cin, cv.cin,
                cv.wt.data() + j * cv.cin * cv.cout, cv.cout, (first && !accumulate) ? 0.0f : 1.0f, out.rows(),
                cv.cout, first ? cv.bias.data() : nullptr, (last && relu) ? 1 : 0);
  }
}

void FastTokenizer::res_blocks(const std::vector<Block>& blocks, Buffer& x) {
  for (const Block& b : blocks) {
    h_.shape(x.T, x.C);
    relu_copy(h_.rows(), x.rows(), x.T * x.C);  // h = relu(x)
    conv(b.conv1, h_, r_, /*relu=*/true, false);   // r = relu(conv1(h))
    conv(b.conv2, r_, x, /*relu=*/false, true);    // x += conv2(r)
  }
}

std::vector<int32_t> FastTokenizer::encode(const Tensor& x_in) {
  const Tensor x = x_in.contiguous();
  const bool ok = (x.ndim() == 3 && x.size(0) == 1 && x.size(1) == D_) || (x.ndim() == 2 && x.size(0) == D_);
  const int64_t T = ok ? x.size(x.ndim() - 1) : 0;
  if (!ok || T < factor_ || T % factor_)
    throw_shape_error("FastTokenizer::encode",
                      "x [1, " + std::to_string(D_) + ", T] with T a multiple of " + std::to_string(factor_), x.shape());
  a_.shape(T, D_);
  for (int64_t c = 0; c < D_; ++c)
    for (int64_t t = 0; t < T; ++t) a_.rows()[t * D_ + c] = x.data()[c * T + t];
  Buffer* cur = &b_;
  Buffer* other = &a_;
  conv(enc_in_, a_, b_, true, false);
  for (const Stage& s : enc_stages_) {
    conv(s.conv, *cur, *other, false, false);
    std::swap(cur, other);
    res_blocks(s.blocks, *cur);
  }
  conv(enc_out_, *cur, *other, false, false);
  const int64_t rows = other->T;
  std::vector<int32_t> codes(static_cast<size_t>(rows));
  scratch_.resize(static_cast<size_t>((rows + 1) * K_));
  nearest_codes(codes.data(), other->rows(), codebook_.data(), rows, K_, C_, scratch_.data());
  return codes;
}

Tensor FastTokenizer::decode(const std::vector<int32_t>& codes) {
  const int64_t Tq = static_cast<int64_t>(codes.size());
  if (Tq < 1) throw std::invalid_argument("FastTokenizer::decode: no codes");
  a_.shape(Tq, C_);
  for (int64_t t = 0; t < Tq; ++t) {
    const int32_t k = codes[t];
    if (k < 0 || k >= K_)
      throw std::invalid_argument("FastTokenizer::decode: code " + std::to_string(k) + " at " + std::to_string(t) +
                                  " outside [0, " + std::to_string(K_) + ")");
    std::memcpy(a_.rows() + t * C_, codebook_.data() + k * C_, C_ * sizeof(float));
  }
  conv(dec_in_, a_, b_, true, false);
  for (const Stage& s : dec_stages_) {
    res_blocks(s.blocks, b_);
    a_.shape(2 * b_.T, b_.C);
    upsample_rows_nearest_x2(a_.rows(), b_.rows(), b_.T, b_.C);
    conv(s.conv, a_, b_, false, false);
  }
  conv(dec_mid_, b_, a_, true, false);
  conv(dec_out_, a_, b_, false, false);
  const int64_t T = b_.T;
  Tensor y = Tensor::empty({1, D_, T});
  for (int64_t t = 0; t < T; ++t)
    for (int64_t c = 0; c < D_; ++c) y.data()[c * T + t] = b_.rows()[t * D_ + c];
  return y;
}

}  // namespace mf::vq

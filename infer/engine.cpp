// The graph-free retargeting engine (see engine.h).
#include "infer/engine.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/kernels/elementwise.h"
#include "core/kernels/gemm.h"
#include "core/kernels/guided_posterior.h"
#include "core/kernels/nn_rows.h"
#include "core/kernels/time_major_rows.h"

namespace mf::infer {

namespace {

const char* side_key(int s) { return s == 0 ? "source" : "target"; }

// core's single-threaded tables of active_isa() (core/kernels/nn_rows.h, elementwise.h): called
// directly so that no OpenMP region is entered whatever the pool size.
RowKernelTable row_kernels() {
  const NnRowKernels& nn = nn_row_kernels();
  return {nn.softmax_forward_rows, nn.layer_norm_forward_rows, &elementwise_isa_kernels()};
}

}  // namespace

void Engine::Buf::shape(int64_t t, int64_t c) {
  T = t;
  C = c;
  std::fill(data, data + kPad * c, 0.0f);
  std::fill(data + (kPad + t) * c, data + (2 * kPad + t) * c, 0.0f);
}

ConvOp Engine::take_conv(const std::string& name, const nlohmann::json& convs) const {
  const std::string& path = file_->path();
  if (!convs.contains(name)) throw ModelFileError(ModelFileError::BadFile, path + ": conv '" + name + "' missing in meta");
  const auto p = convs.at(name).get<std::vector<int64_t>>();
  if (p.size() != 6) throw ModelFileError(ModelFileError::BadFile, path + ": conv '" + name + "' needs [cin, cout, k, stride, pad, dil]");
  ConvOp c;
  c.cin = p[0], c.cout = p[1], c.k = p[2], c.stride = p[3], c.pad = p[4], c.dil = p[5];
  if (c.cin < 1 || c.cout < 1 || c.k < 1 || c.stride < 1 || c.pad < 0 || c.pad > kPad || c.dil < 1 ||
      (c.dil > 1 && c.stride != 1))
    throw ModelFileError(ModelFileError::BadFile, path + ": conv '" + name + "' has unsupported parameters");
  c.wt = file_->f32(name + ".wt", {c.k * c.cin, c.cout});
  c.bias = file_->f32(name + ".b", {c.cout});
  return c;
}

void Engine::load_side(int s, const nlohmann::json& m) {
  CharacterSide& cs = sides_[s];
  const std::string key = side_key(s);
  cs.name = m.at("name").get<std::string>();
  cs.channels = m.at("channels").get<std::vector<std::string>>();
  cs.D = m.at("input_dim").get<int64_t>();
  cs.K = m.at("nb_code").get<int64_t>();
  cs.C = m.at("code_dim").get<int64_t>();
  cs.factor = m.at("factor").get<int64_t>();
  const int64_t down_t = m.at("down_t").get<int64_t>(), depth = m.at("depth").get<int64_t>();
  if (int64_t(cs.channels.size()) != cs.D || cs.factor < 1 || window_ % cs.factor || window_ / cs.factor != L_)
    throw ModelFileError(ModelFileError::BadFile, file_->path() + ": " + key + " side: channel count, downsampling or token count inconsistent");
  cs.mean = file_->f64(key + ".mean", {cs.D});
  cs.std = file_->f64(key + ".std", {cs.D});
  cs.codebook = file_->f32(key + ".codebook", {cs.K, cs.C});
  cs.codebook_t.assign(static_cast<size_t>(cs.K * cs.C), 0.0f);
  cs.code_norms.assign(static_cast<size_t>(cs.K), 0.0f);
  for (int64_t k = 0; k < cs.K; ++k) {
    float n = 0;
    for (int64_t c = 0; c < cs.C; ++c) {
      const float v = cs.codebook[k * cs.C + c];
      n += v * v;
      cs.codebook_t[c * cs.K + k] = v;
    }
    cs.code_norms[k] = n;
  }
  const nlohmann::json& convs = m.at("convs");
  auto blocks = [&](const std::string& stage) {
    std::vector<ResBlockOp> b;
    for (int64_t j = 0; j < depth; ++j) {
      const std::string p = key + "." + stage + ".b" + std::to_string(j);
      b.push_back({take_conv(p + ".c1", convs), take_conv(p + ".c2", convs)});
    }
    return b;
  };
  // The down_t stages of the stack `part` ("enc", "dec"), each a conv (`conv`: "down", "up") and its blocks.
  auto stages = [&](const std::string& part, const char* conv) {
    std::vector<StageOp> s;
    for (int64_t i = 0; i < down_t; ++i) {
      const std::string st = part + ".s" + std::to_string(i);
      s.push_back({take_conv(key + "." + st + "." + conv, convs), blocks(st)});
    }
    return s;
  };
  if (m.at("encoder").get<bool>()) {
    cs.encoder.present = true;
    cs.encoder.first = take_conv(key + ".enc.in", convs);
    cs.encoder.stages = stages("enc", "down");
    cs.encoder.last = take_conv(key + ".enc.out", convs);
  }
  if (m.at("decoder").get<bool>()) {
    cs.decoder.present = true;
    cs.decoder.first = take_conv(key + ".dec.in", convs);
    cs.decoder.stages = stages("dec", "up");
    cs.decoder.mid = take_conv(key + ".dec.mid", convs);
    cs.decoder.last = take_conv(key + ".dec.out", convs);
  }
  // Walk the shapes once: every conv must take the channels it is given, every activation fit
  // the window-sized buffers, and the stacks end at [L, C] (encoder) and [W, D] (decoder).
  auto bad = [&](const std::string& what) { return ModelFileError(ModelFileError::BadFile, file_->path() + ": " + key + " " + what); };
  auto step = [&](const ConvOp& c, int64_t& T, int64_t& Cc, const char* where) {
    if (c.cin != Cc) throw bad(std::string(where) + ": conv takes " + std::to_string(c.cin) + " channels, gets " + std::to_string(Cc));
    T = (T + 2 * c.pad - c.dil * (c.k - 1) - 1) / c.stride + 1;
    if (T < 1 || T > window_) throw bad(std::string(where) + ": activation length outside [1, window]");
    Cc = c.cout;
  };
  auto blocks_ok = [&](const StageOp& st, int64_t T, int64_t Cc, const char* where) {
    for (const ResBlockOp& b : st.blocks) {
      int64_t t1 = T, c1 = Cc;
      step(b.conv1, t1, c1, where);
      step(b.conv2, t1, c1, where);
      if (t1 != T || c1 != Cc) throw bad(std::string(where) + ": a residual block changes the shape");
    }
  };
  if (cs.encoder.present) {
    int64_t T = window_, Cc = cs.D;
    step(cs.encoder.first, T, Cc, "encoder");
    for (const StageOp& st : cs.encoder.stages) {
      step(st.conv, T, Cc, "encoder");
      blocks_ok(st, T, Cc, "encoder");
    }
    step(cs.encoder.last, T, Cc, "encoder");
    if (T != L_ || Cc != cs.C) throw bad("encoder does not end at [tokens, code_dim]");
  }
  if (cs.decoder.present) {
    int64_t T = L_, Cc = cs.C;
    step(cs.decoder.first, T, Cc, "decoder");
    for (const StageOp& st : cs.decoder.stages) {
      blocks_ok(st, T, Cc, "decoder");
      T *= 2;
      if (T > window_) throw bad("decoder upsamples past the window");
      step(st.conv, T, Cc, "decoder");
    }
    step(cs.decoder.mid, T, Cc, "decoder");
    step(cs.decoder.last, T, Cc, "decoder");
    if (T != window_ || Cc != cs.D) throw bad("decoder does not end at [window, input_dim]");
  }
}

Engine::Engine(const std::string& path, int threads, bool map) : Engine(std::make_unique<ModelFile>(path, map), threads) {}

Engine::Engine(std::unique_ptr<ModelFile> file, int threads) : file_(std::move(file)), threads_(std::max(1, threads)) {
  if (!file_) throw EngineError(EngineError::Argument, "Engine: no model file");
  const std::string& path = file_->path();
  kern_ = &sgemm_isa_kernels();
  rows_ = row_kernels();
  const nlohmann::json& m = file_->meta();
  try {
    if (m.value("format", "") != "moreflow-retargeter")
      throw ModelFileError(ModelFileError::BadFile, path + ": meta format '" + m.value("format", "") + "', expected 'moreflow-retargeter'");
    window_ = m.at("window").get<int64_t>();
    fps_ = m.at("fps").get<double>();
    kappa_exponent_ = m.at("kappa_exponent").get<double>();
    const nlohmann::json& f = m.at("flow");
    d_ = f.at("d_model").get<int64_t>();
    layers_ = f.at("layers").get<int64_t>();
    heads_ = f.at("heads").get<int64_t>();
    F_ = f.at("d_ff").get<int64_t>();
    L_ = f.at("seq_len").get<int64_t>();
    Vs_ = f.at("source_vocab").get<int64_t>();
    Vt_ = f.at("target_vocab").get<int64_t>();
    num_cond_ = f.at("num_conditions").get<int64_t>();
    cond_max_dim_ = f.at("cond_max_dim").get<int64_t>();
    ln_eps_ = f.value("layer_norm_eps", 1e-5);
    cond_stat_w_ = std::max<int64_t>(1, cond_max_dim_);
    // The scratch arena is sized from the window (carve): a window no file of this size could
    // train must not make the open allocate terabytes (the other sizes are tensor shapes, which
    // the file's own size bounds).
    if (window_ < 1 || window_ > kMaxWindow)
      throw ModelFileError(ModelFileError::BadFile, path + ": meta field 'window' is " + std::to_string(window_) +
                                                        " frames, expected 1 to " + std::to_string(kMaxWindow));
    if (d_ < 1 || heads_ < 1 || d_ % heads_ || L_ < 1 || window_ < L_ || num_cond_ < 1)
      throw ModelFileError(ModelFileError::BadFile, path + ": flow architecture fields inconsistent");
    for (int s = 0; s < 2; ++s) load_side(s, m.at("sides").at(side_key(s)));
    if (sides_[0].K != Vs_ || sides_[1].K != Vt_)
      throw ModelFileError(ModelFileError::BadFile, path + ": vocabulary sizes differ from the codebooks");
    for (const auto& c : m.at("conditions")) {
      ConditionInfo ci;
      ci.name = c.at("name").get<std::string>();
      ci.dim[0] = c.at("dim_source").get<int64_t>();
      ci.dim[1] = c.at("dim_target").get<int64_t>();
      if (ci.dim[0] > cond_max_dim_ || ci.dim[1] > cond_max_dim_)
        throw ModelFileError(ModelFileError::BadFile, path + ": condition " + ci.name + " wider than cond_max_dim");
      conditions_.push_back(ci);
    }
    if (int64_t(conditions_.size()) != num_cond_ || conditions_[0].name != "null")
      throw ModelFileError(ModelFileError::BadFile, path + ": the condition list must have num_conditions entries, null first");
    if (!sides_[0].encoder.present || !sides_[1].decoder.present)
      throw ModelFileError(ModelFileError::BadFile, path + ": the source encoder or the target decoder is missing");
  } catch (const ModelFileError&) {
    throw;
  } catch (const std::exception& e) {
    throw ModelFileError(ModelFileError::BadFile, path + ": meta: " + e.what());
  }
  const int64_t d = d_, cin = num_cond_ + cond_max_dim_;
  tok_ = file_->f32("flow.token_embedding", {Vs_ + Vt_, d});
  pos_ = file_->f32("flow.positions", {L_, d});
  null_ = file_->f32("flow.null_condition", {d});
  dir_ = file_->f32("flow.direction_embedding", {2, d});
  time0_wt_ = file_->f32("flow.time0.wt", {d, d});
  time0_b_ = file_->f32("flow.time0.b", {d});
  time2_wt_ = file_->f32("flow.time2.wt", {d, d});
  time2_b_ = file_->f32("flow.time2.b", {d});
  cond0_wt_ = file_->f32("flow.cond0.wt", {cin, d});
  cond0_b_ = file_->f32("flow.cond0.b", {d});
  cond2_wt_ = file_->f32("flow.cond2.wt", {d, d});
  cond2_b_ = file_->f32("flow.cond2.b", {d});
  head_t_wt_ = file_->f32("flow.head_target.wt", {d, Vt_});
  head_t_b_ = file_->f32("flow.head_target.b", {Vt_});
  head_s_wt_ = file_->f32("flow.head_source.wt", {d, Vs_});
  head_s_b_ = file_->f32("flow.head_source.b", {Vs_});
  cond_mean_ = file_->f32("flow.cond_mean", {num_cond_, cond_stat_w_});
  cond_std_ = file_->f32("flow.cond_std", {num_cond_, cond_stat_w_});
  for (int64_t i = 0; i < layers_; ++i) {
    const std::string p = "flow.layer" + std::to_string(i) + ".";
    EncoderLayerOp w;
    w.qkv_wt = file_->f32(p + "qkv.wt", {d, 3 * d});
    w.qkv_b = file_->f32(p + "qkv.b", {3 * d});
    w.out_wt = file_->f32(p + "out.wt", {d, d});
    w.out_b = file_->f32(p + "out.b", {d});
    w.ff1_wt = file_->f32(p + "ff1.wt", {d, F_});
    w.ff1_b = file_->f32(p + "ff1.b", {F_});
    w.ff2_wt = file_->f32(p + "ff2.wt", {F_, d});
    w.ff2_b = file_->f32(p + "ff2.b", {d});
    w.ln1_w = file_->f32(p + "norm1.w", {d});
    w.ln1_b = file_->f32(p + "norm1.b", {d});
    w.ln2_w = file_->f32(p + "norm2.w", {d});
    w.ln2_b = file_->f32(p + "norm2.b", {d});
    layer_ops_.push_back(w);
  }
  carve();
}

int64_t Engine::weight_bytes() const {
  int64_t b = file_->mapped() ? 0 : static_cast<int64_t>(file_->file_bytes());
  for (const CharacterSide& s : sides_) b += static_cast<int64_t>((s.codebook_t.size() + s.code_norms.size()) * sizeof(float));
  return b;
}

void Engine::carve() {
  int64_t cmax = 1, dmax = 1, kmax = 1;
  auto see = [&](const ConvOp& c) { cmax = std::max({cmax, c.cin, c.cout}); };
  for (const CharacterSide& s : sides_) {
    cmax = std::max({cmax, s.D, s.C});
    dmax = std::max(dmax, s.D);
    kmax = std::max(kmax, s.K);
    for (const ConvStack* st : {&s.encoder, &s.decoder}) {
      if (!st->present) continue;
      see(st->first), see(st->last);
      if (st == &s.decoder) see(st->mid);
      for (const StageOp& g : st->stages) {
        see(g.conv);
        for (const ResBlockOp& b : g.blocks) see(b.conv1), see(b.conv2);
      }
    }
  }
  const int64_t buf = (window_ + 2 * kPad) * cmax, rows = 2 * L_, vmax = std::max(Vs_, Vt_);
  const int64_t sizes[] = {buf, buf, buf, buf,                        // a b h r
                           window_ * dmax, window_ * dmax,            // norm_in norm_out
                           L_ * kmax, L_ * cmax,                      // dots latent
                           rows * d_, rows * 3 * d_, rows * d_, rows * d_, rows * F_,  // hid qkv ctx tmp ff
                           rows * vmax, rows * vmax, L_ * vmax, L_, L_,  // logits probs guided scores attn
                           rows, rows,                                // ln mean rstd
                           d_, d_, d_, num_cond_ + cond_max_dim_, d_, 2 * d_, L_,  // sin t1 temb cond_in c1 econd conf
                           L_, L_};                                   // x order (int32)
  int64_t total = 0;
  for (int64_t s : sizes) total += (s + 15) / 16 * 16;  // 64-byte aligned pieces
  arena_.assign(static_cast<size_t>(total + 16), 0.0f);
  float* base = arena_.data();
  base += (16 - (reinterpret_cast<uintptr_t>(base) / sizeof(float)) % 16) % 16;
  size_t i = 0;
  auto take = [&]() {
    float* p = base;
    base += (sizes[i++] + 15) / 16 * 16;
    return p;
  };
  a_.data = take(), b_.data = take(), h_.data = take(), r_.data = take();
  norm_in_ = take(), norm_out_ = take(), dots_ = take(), latent_ = take();
  hid_ = take(), qkv_ = take(), ctx_ = take(), tmp_ = take(), ff_ = take();
  logits_ = take(), probs_ = take(), guided_ = take(), scores_ = take(), attn_ = take();
  ln_mean_ = take(), ln_rstd_ = take();
  sin_ = take(), t1_ = take(), temb_ = take(), cond_in_ = take(), c1_ = take(), econd_ = take(), conf_ = take();
  x_ = reinterpret_cast<int32_t*>(take());
  order_ = reinterpret_cast<int32_t*>(take());
}

void Engine::gemm_cols(int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* Wt, float beta, float* C,
                       int64_t ldc, const float* bias, bool relu) {
  if (threads_ > 1 && N >= 64 && M * N * K >= (int64_t{1} << 16)) {
    const int nt = threads_;
#pragma omp parallel num_threads(nt)
    {
      const int64_t nth = omp_get_num_threads(), ith = omp_get_thread_num();
      const int64_t chunk = ((N + nth - 1) / nth + 15) / 16 * 16;
      const int64_t j0 = std::min(N, ith * chunk), j1 = std::min(N, j0 + chunk);
      if (j1 > j0)
        kern_->direct(false, M, j1 - j0, K, 1.0f, A, lda, Wt + j0, N, beta, C + j0, ldc, bias ? bias + j0 : nullptr,
                      relu ? 1 : 0);
    }
    return;
  }
  kern_->direct(false, M, N, K, 1.0f, A, lda, Wt, N, beta, C, ldc, bias, relu ? 1 : 0);
}

// y[t, o] = epi(b[o] + sum_j sum_c x[s t + j d - pad, c] W[o, c, j]) on time-major rows (see
// vq/fast_infer.h): one GEMM for d = 1, one per tap accumulated for d > 1.
void Engine::conv(const ConvOp& cv, Buf& in, Buf& out, bool relu, bool accumulate) {
  const int64_t t_out = (in.T + 2 * cv.pad - cv.dil * (cv.k - 1) - 1) / cv.stride + 1;
  if (!accumulate) out.shape(t_out, cv.cout);
  const float* x = in.rows();
  if (cv.dil == 1) {
    gemm_cols(t_out, cv.cout, cv.k * cv.cin, x - cv.pad * cv.cin, cv.stride * cv.cin, cv.wt, accumulate ? 1.0f : 0.0f,
              out.rows(), cv.cout, cv.bias, relu);
    return;
  }
  for (int64_t j = 0; j < cv.k; ++j) {
    const bool first = j == 0, last = j == cv.k - 1;
    gemm_cols(t_out, cv.cout, cv.cin, x + (j * cv.dil - cv.pad) * cv.cin, cv.cin, cv.wt + j * cv.cin * cv.cout,
              (first && !accumulate) ? 0.0f : 1.0f, out.rows(), cv.cout, first ? cv.bias : nullptr, last && relu);
  }
}

void Engine::res_blocks(const std::vector<ResBlockOp>& blocks, Buf& x) {
  for (const ResBlockOp& b : blocks) {
    h_.shape(x.T, x.C);
    relu_copy(h_.rows(), x.rows(), x.T * x.C);  // h = relu(x)
    conv(b.conv1, h_, r_, true, false);  // r = relu(conv1(h))
    conv(b.conv2, r_, x, false, true);   // x += conv2(r)
  }
}

void Engine::encode(const CharacterSide& s, const float* normalized, int32_t* codes) {
  a_.shape(window_, s.D);
  std::memcpy(a_.rows(), normalized, sizeof(float) * window_ * s.D);
  conv(s.encoder.first, a_, b_, true, false);
  Buf* cur = &b_;
  Buf* other = &a_;
  for (const StageOp& st : s.encoder.stages) {
    conv(st.conv, *cur, *other, false, false);
    std::swap(cur, other);
    res_blocks(st.blocks, *cur);
  }
  conv(s.encoder.last, *cur, *other, false, false);
  // idx = argmin_k |e_k|^2 - 2 z . e_k (ties: lowest k), as vq::nearest_codes
  const int64_t rows = other->T;
  gemm_cols(rows, s.K, s.C, other->rows(), s.C, s.codebook_t.data(), 0.0f, dots_, s.K, nullptr, false);
  for (int64_t i = 0; i < rows; ++i) {
    float best = std::numeric_limits<float>::infinity();
    int32_t best_k = 0;
    for (int64_t k = 0; k < s.K; ++k) {
      const float dist = s.code_norms[k] - 2.0f * dots_[i * s.K + k];
      if (dist < best) best = dist, best_k = static_cast<int32_t>(k);
    }
    codes[i] = best_k;
  }
}

void Engine::decode(const CharacterSide& s, const int32_t* codes, float* normalized) {
  a_.shape(L_, s.C);
  for (int64_t t = 0; t < L_; ++t) std::memcpy(a_.rows() + t * s.C, s.codebook + codes[t] * s.C, sizeof(float) * s.C);
  conv(s.decoder.first, a_, b_, true, false);
  for (const StageOp& st : s.decoder.stages) {
    res_blocks(st.blocks, b_);
    a_.shape(2 * b_.T, b_.C);
    upsample_rows_nearest_x2(a_.rows(), b_.rows(), b_.T, b_.C);
    conv(st.conv, a_, b_, false, false);
  }
  conv(s.decoder.mid, b_, a_, true, false);
  conv(s.decoder.last, a_, b_, false, false);
  std::memcpy(normalized, b_.rows(), sizeof(float) * window_ * s.D);
}

// x1 = LN1(x + out_proj(softmax(Q K^T / sqrt E) V)); x = LN2(x1 + W2 gelu(W1 x1 + b1) + b2)
void Engine::encoder_layer(const EncoderLayerOp& w, int64_t rows) {
  const int64_t d = d_, E = d_ / heads_, copies = rows / L_;
  gemm_cols(rows, 3 * d, d, hid_, d, w.qkv_wt, 0.0f, qkv_, 3 * d, w.qkv_b, false);  // [rows, 3d]
  const float scale = static_cast<float>(1.0 / std::sqrt(double(E)));
  for (int64_t k = 0; k < copies; ++k)
    for (int64_t hh = 0; hh < heads_; ++hh)
      for (int64_t l = 0; l < L_; ++l) {
        const float* q = qkv_ + (k * L_ + l) * 3 * d + hh * E;
        for (int64_t m = 0; m < L_; ++m) {
          const float* kk = qkv_ + (k * L_ + m) * 3 * d + d + hh * E;
          float s = 0;
          for (int64_t e = 0; e < E; ++e) s += q[e] * kk[e];
          scores_[m] = s * scale;
        }
        rows_.softmax(attn_, scores_, 1, L_);
        float* c = ctx_ + (k * L_ + l) * d + hh * E;
        for (int64_t e = 0; e < E; ++e) c[e] = 0.0f;
        for (int64_t m = 0; m < L_; ++m) {
          const float* v = qkv_ + (k * L_ + m) * 3 * d + 2 * d + hh * E;
          for (int64_t e = 0; e < E; ++e) c[e] += attn_[m] * v[e];
        }
      }
  gemm_cols(rows, d, d, ctx_, d, w.out_wt, 0.0f, tmp_, d, w.out_b, false);
  for (int64_t i = 0; i < rows * d; ++i) tmp_[i] = hid_[i] + tmp_[i];
  rows_.layer_norm(hid_, ln_mean_, ln_rstd_, tmp_, w.ln1_w, w.ln1_b, rows, d, static_cast<float>(ln_eps_));
  gemm_cols(rows, F_, d, hid_, d, w.ff1_wt, 0.0f, ff_, F_, w.ff1_b, false);
  rows_.ew->gelu_forward(ff_, ff_, rows * F_);
  gemm_cols(rows, d, F_, ff_, F_, w.ff2_wt, 0.0f, tmp_, d, w.ff2_b, false);
  for (int64_t i = 0; i < rows * d; ++i) tmp_[i] = hid_[i] + tmp_[i];
  rows_.layer_norm(hid_, ln_mean_, ln_rstd_, tmp_, w.ln2_w, w.ln2_b, rows, d, static_cast<float>(ln_eps_));
}

const float* Engine::posterior(const RetargetRequest& req, double q, int64_t copies, bool need_null, int64_t V) {
  const int64_t d = d_, rows = copies * L_;
  // temb = MLP_t(sinusoid(1000 q)): sin_[2j] = sin(1000 q w_j), sin_[2j+1] = cos(.), w_j = 10000^(-2j/d)
  const double qf = double(static_cast<float>(q));
  for (int64_t j = 0; j < d / 2; ++j) {
    const double a = 1000.0 * qf * std::pow(10000.0, -2.0 * double(j) / double(d));
    sin_[2 * j] = static_cast<float>(std::sin(a));
    sin_[2 * j + 1] = static_cast<float>(std::cos(a));
  }
  if (d % 2) sin_[d - 1] = 0.0f;
  gemm_cols(1, d, d, sin_, d, time0_wt_, 0.0f, t1_, d, time0_b_, false);
  rows_.ew->silu_forward(t1_, t1_, d);
  gemm_cols(1, d, d, t1_, d, time2_wt_, 0.0f, temb_, d, time2_b_, false);
  const float* dir = dir_ + (req.reverse ? d : 0);
  for (int64_t k = 0; k < copies; ++k) {
    const float* ec = econd_ + k * d;
    for (int64_t l = 0; l < L_; ++l) {
      const float* tok = tok_ + int64_t(x_[l]) * d;
      const float* pos = pos_ + l * d;
      float* h = hid_ + (k * L_ + l) * d;
      for (int64_t j = 0; j < d; ++j) h[j] = (tok[j] + pos[j]) + ((temb_[j] + ec[j]) + dir[j]);
    }
  }
  for (const EncoderLayerOp& w : layer_ops_) encoder_layer(w, rows);
  gemm_cols(rows, V, d, hid_, d, req.reverse ? head_s_wt_ : head_t_wt_, 0.0f, logits_, V,
            req.reverse ? head_s_b_ : head_t_b_, false);
  rows_.softmax(probs_, logits_, rows, V);
  if (copies == 1) return probs_;
  // p = (1 - g) p_null + g p_cond, clipped at 0 and renormalised when negative: rows [0, L) of
  // probs_ are the null copy's, [L, 2L) the condition's
  guided_posterior_rows(guided_, probs_, probs_ + L_ * V, L_, V, req.guidance);
  (void)need_null;
  return guided_;
}

int64_t Engine::condition_index(const char* name) const {
  const std::string_view want = name ? name : "null";
  for (size_t c = 0; c < conditions_.size(); ++c)
    if (conditions_[c].name == want) return static_cast<int64_t>(c);
  std::string all;
  for (size_t c = 0; c < conditions_.size(); ++c) all += (c ? ", " : "") + conditions_[c].name;
  throw EngineError(EngineError::UnknownCondition, "condition '" + std::string(want) + "' is not in the model's set (" + all + ")");
}

// x_ [L] input codes (the input side's, in [0, V_in)) -> output codes [L] in [0, V_out).
void Engine::sample_codes(const RetargetRequest& req) {
  // the per-copy condition embedding: null -> e_null; c -> MLP_c([onehot(c); (phi - mean_c) / std_c; 0])
  const int64_t c = req.condition, d = d_;
  const bool need_null = c == 0 || req.guidance != 1.0, need_cond = c != 0 && req.guidance != 0.0;
  const int64_t copies = (need_null ? 1 : 0) + (need_cond ? 1 : 0);
  int64_t k = 0;
  if (need_null) std::copy(null_, null_ + d, econd_ + (k++) * d);
  if (need_cond) {
    const int64_t w = num_cond_ + cond_max_dim_;
    std::fill(cond_in_, cond_in_ + w, 0.0f);
    cond_in_[c] = 1.0f;
    for (int64_t j = 0; j < req.phi_dim; ++j)
      cond_in_[num_cond_ + j] = (req.phi[j] - cond_mean_[c * cond_stat_w_ + j]) / cond_std_[c * cond_stat_w_ + j];
    gemm_cols(1, d, w, cond_in_, w, cond0_wt_, 0.0f, c1_, d, cond0_b_, false);
    rows_.ew->silu_forward(c1_, c1_, d);
    gemm_cols(1, d, d, c1_, d, cond2_wt_, 0.0f, econd_ + k * d, d, cond2_b_, false);
  }
  // guided Euler sampler, most-likely jumps (flow/sampler.h)
  const int64_t out_offset = req.reverse ? 0 : Vs_, V = req.reverse ? Vs_ : Vt_;
  if (req.reverse)
    for (int64_t l = 0; l < L_; ++l) x_[l] += static_cast<int32_t>(Vs_);
  const double h = 1.0 / req.steps;
  auto is_output = [&](int32_t id) { return id >= out_offset && id < out_offset + V; };
  auto argmax_row = [V](const float* p) { return static_cast<int32_t>(std::max_element(p, p + V) - p); };
  int first_step = 0;
  if (req.held) {  // token stitching: held positions take their output tokens from the start
    int64_t held = 0;
    for (int64_t l = 0; l < L_; ++l) {  // values checked by the caller (api.cpp: [-1, V))
      const int32_t v = req.held[l];
      if (v >= 0 && v < V) x_[l] = static_cast<int32_t>(out_offset + v), ++held;
    }
    const double share = double(held) / double(L_);
    const double q0 = share <= 0 ? 0.0 : std::pow(share, 1.0 / kappa_exponent_);
    first_step = static_cast<int>(std::clamp<long long>(std::llround(q0 * req.steps), 0, std::max(0, req.steps - 1)));
  }
  if (req.first_step >= 0) first_step = req.first_step;
  for (int s = first_step; s < req.steps; ++s) {
    const double q = s * h;
    const bool last = s + 1 == req.steps;
    const float* p = posterior(req, q, copies, need_null, V);
    double lambda = 1.0;
    if (!last) {  // (kappa(q + h) - kappa(q)) / (1 - kappa(q)), kappa(q) = q^a (flow/path.h)
      auto kappa = [&](double t) { return t <= 0 ? 0.0 : (t >= 1 ? 1.0 : std::pow(t, kappa_exponent_)); };
      const double k0 = kappa(q), k1 = kappa(q + h);
      lambda = k0 >= 1.0 ? 1.0 : std::clamp((k1 - k0) / (1.0 - k0), 0.0, 1.0);
    }
    if (last) {
      for (int64_t l = 0; l < L_; ++l)
        if (!req.held || req.held[l] < 0 || req.held[l] >= V) x_[l] = static_cast<int32_t>(out_offset + argmax_row(p + l * V));
      continue;
    }
    // the round(lambda m) most confident of the m positions still holding input tokens jump
    int64_t m = 0;
    for (int64_t l = 0; l < L_; ++l)
      if (!is_output(x_[l])) {
        order_[m] = static_cast<int32_t>(l);
        conf_[m] = *std::max_element(p + l * V, p + (l + 1) * V);
        ++m;
      }
    for (int64_t i = 1; i < m; ++i) {  // stable insertion sort by confidence, descending
      const int32_t o = order_[i];
      const float cf = conf_[i];
      int64_t j = i;
      for (; j > 0 && conf_[j - 1] < cf; --j) order_[j] = order_[j - 1], conf_[j] = conf_[j - 1];
      order_[j] = o, conf_[j] = cf;
    }
    const int64_t n = static_cast<int64_t>(std::llround(lambda * double(m)));
    for (int64_t j = 0; j < n; ++j) x_[order_[j]] = static_cast<int32_t>(out_offset + argmax_row(p + order_[j] * V));
  }
  for (int64_t l = 0; l < L_; ++l) x_[l] -= static_cast<int32_t>(out_offset);
}

void Engine::sample_tokens(const RetargetRequest& req, const int32_t* codes_in, int32_t* codes_out) {
  if (req.condition < 0 || req.condition >= num_cond_)
    throw EngineError(EngineError::Argument, "sample_tokens: condition index " + std::to_string(req.condition) + " outside [0, " +
                                                 std::to_string(num_cond_) + ")");
  if (req.steps < 1) throw EngineError(EngineError::Argument, "sample_tokens: steps must be at least 1");
  if (req.first_step >= req.steps)
    throw EngineError(EngineError::Argument, "sample_tokens: first_step " + std::to_string(req.first_step) + " is not below steps " +
                                                 std::to_string(req.steps));
  if (req.condition != 0) {
    const int64_t want = conditions_[size_t(req.condition)].dim[req.reverse ? 1 : 0];
    if (!req.phi || req.phi_dim != want)
      throw EngineError(EngineError::Argument, "sample_tokens: condition " + conditions_[size_t(req.condition)].name + " takes " +
                                                   std::to_string(want) + " Phi values, got " + std::to_string(req.phi_dim));
  }
  const int64_t V_in = req.reverse ? Vt_ : Vs_;
  for (int64_t l = 0; l < L_; ++l) {
    if (codes_in[l] < 0 || codes_in[l] >= V_in)
      throw EngineError(EngineError::Argument, "sample_tokens: input code " + std::to_string(codes_in[l]) + " at position " +
                                                   std::to_string(l) + " outside [0, " + std::to_string(V_in) + ")");
    x_[l] = codes_in[l];
  }
  sample_codes(req);
  std::copy(x_, x_ + L_, codes_out);
}

void Engine::retarget(const RetargetRequest& req, const float* input, float* out, int32_t* codes_in, int32_t* codes_out,
                      float* normalized_out) {
  const int in_s = req.reverse ? 1 : 0, out_s = 1 - in_s;
  const CharacterSide& is = sides_[in_s];
  const CharacterSide& os = sides_[out_s];
  // normalise: (x - mean) / std (double, as kin::normalize_features)
  for (int64_t t = 0; t < window_; ++t)
    for (int64_t c = 0; c < is.D; ++c)
      norm_in_[t * is.D + c] = static_cast<float>((double(input[t * is.D + c]) - is.mean[c]) / is.std[c]);
  encode(is, norm_in_, x_);
  if (codes_in) std::copy(x_, x_ + L_, codes_in);
  sample_codes(req);
  if (codes_out) std::copy(x_, x_ + L_, codes_out);
  float* dst = normalized_out ? normalized_out : norm_out_;
  decode(os, x_, dst);
  if (normalized_out) return;
  for (int64_t t = 0; t < window_; ++t)  // x std + mean (double, as kin::denormalize_features)
    for (int64_t ch = 0; ch < os.D; ++ch)
      out[t * os.D + ch] = static_cast<float>(double(norm_out_[t * os.D + ch]) * os.std[ch] + os.mean[ch]);
}

}  // namespace mf::infer

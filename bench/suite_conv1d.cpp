// `moreflow-bench conv1d`: the conv1d kernels (core/kernels/conv1d.h) at the VQ-VAE shapes.
//
//   moreflow-bench conv1d [--json] [--repeats N] [--threads 1,2] [--batch 64] [--channels 512]
//
// For each layer shape it first checks the fast forward, backward-input and backward-weight
// kernels against the naive reference on sample 0 (forward) and on a 2-sample batch (backward),
// then times, at each thread count: the forward kernel (median and min ms), the forward's GEMM
// alone on a ready im2col buffer (what the method costs above a perfect GEMM), the per-sample
// alternative (im2col + one [C_out, C_in*K] x [C_in*K, T_out] GEMM per sample, no permutes),
// backward input and backward weight (+ bias). GFLOP/s count 2*C_out*C_in*K*N*T_out per pass.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "bench/suite_registry.h"
#include "bench/timing.h"
#include "core/kernels/conv1d.h"
#include "core/kernels/gemm.h"
#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/rng.h"

namespace {

struct LayerShape {
  const char* name;
  int64_t length, kernel_size, stride, padding, dilation;
};

// Encoder/decoder layers of the motion VQ-VAE: residual dilated convs at T = 32/16/8, the
// stride-2 downsampling convs and a pointwise projection.
const LayerShape kLayers[] = {
    {"res-t32-d1", 32, 3, 1, 1, 1}, {"res-t32-d3", 32, 3, 1, 3, 3}, {"res-t32-d9", 32, 3, 1, 9, 9},
    {"down-t32", 32, 4, 2, 1, 1},   {"down-t16", 16, 4, 2, 1, 1},   {"res-t8-d9", 8, 3, 1, 9, 9},
    {"pw-t16", 16, 1, 1, 0, 1},
};

std::vector<float> random_floats(int64_t n, uint64_t seed) {
  std::vector<float> v(static_cast<size_t>(n));
  mf::Rng rng(seed);
  for (auto& x : v) x = rng.uniform(-1.0f, 1.0f);
  return v;
}

// max |a - b| / (1 + |b|)
double max_rel_diff(const float* a, const std::vector<double>& b) {
  double worst = 0;
  for (size_t i = 0; i < b.size(); ++i) worst = std::max(worst, std::fabs(a[i] - b[i]) / (1.0 + std::fabs(b[i])));
  return worst;
}

// Fast kernels vs the double reference on a 2-sample batch of this layer shape; the max relative
// difference over y, dx, dw, dbias.
double validate(mf::Conv1dGeometry g) {
  g.batch = 2;
  const int64_t To = g.out_length();
  const int64_t nx = g.batch * g.in_channels * g.in_length, nw = g.out_channels * g.in_channels * g.kernel_size;
  const int64_t ny = g.batch * g.out_channels * To;
  std::vector<float> x = random_floats(nx, 1), w = random_floats(nw, 2), b = random_floats(g.out_channels, 3),
                     dy = random_floats(ny, 4);
  std::vector<double> xd(x.begin(), x.end()), wd(w.begin(), w.end()), bd(b.begin(), b.end()), dyd(dy.begin(), dy.end());
  std::vector<double> y_ref(ny), dx_ref(nx, 0.0), dw_ref(nw, 0.0), db_ref(g.out_channels, 0.0);
  mf::conv1d_forward_reference(y_ref.data(), xd.data(), wd.data(), bd.data(), g);
  mf::conv1d_backward_input_reference(dx_ref.data(), dyd.data(), wd.data(), g);
  mf::conv1d_backward_weight_reference(dw_ref.data(), db_ref.data(), dyd.data(), xd.data(), g);
  std::vector<float> ws(static_cast<size_t>(mf::conv1d_workspace_size(g))), y(ny), dx(nx, 0.0f), dw(nw, 0.0f),
      db(g.out_channels, 0.0f);
  mf::conv1d_forward(y.data(), x.data(), w.data(), b.data(), g, ws.data());
  mf::conv1d_backward_input(dx.data(), dy.data(), w.data(), g, ws.data());
  mf::conv1d_backward_weight(dw.data(), db.data(), dy.data(), x.data(), g, ws.data());
  return std::max({max_rel_diff(y.data(), y_ref), max_rel_diff(dx.data(), dx_ref), max_rel_diff(dw.data(), dw_ref),
                   max_rel_diff(db.data(), db_ref)});
}

int run_conv1d(const mf::bench::Args& args) {
  const int64_t batch = std::stoll(args.get("--batch", "64"));
  const int64_t channels = std::stoll(args.get("--channels", "512"));
  if (!args.json)
    std::printf("conv1d, N = %lld, C_in = C_out = %lld, ISA %s; median ms of %d [min], (GFLOP/s)\n",
                static_cast<long long>(batch), static_cast<long long>(channels), mf::isa_name(mf::active_isa()),
                args.repeats);
  int status = 0;
  for (const LayerShape& L : kLayers) {
    mf::Conv1dGeometry g;
    g.batch = batch;
    g.in_channels = g.out_channels = channels;
    g.in_length = L.length;
    g.kernel_size = L.kernel_size;
    g.stride = L.stride;
    g.padding = L.padding;
    g.dilation = L.dilation;
    const int64_t To = g.out_length(), CK = channels * L.kernel_size;
    const double err = validate(g);
    if (!(err < 1e-4)) {
      std::fprintf(stderr, "conv1d %s: fast kernels differ from the reference (max rel diff %g)\n", L.name, err);
      status = 1;
      continue;
    }
    const int64_t nx = batch * channels * L.length, nw = channels * CK, ny = batch * channels * To;
    std::vector<float> x = random_floats(nx, 5), w = random_floats(nw, 6), b = random_floats(channels, 7),
                       dy = random_floats(ny, 8);
    std::vector<float> ws(static_cast<size_t>(mf::conv1d_workspace_size(g))), y(ny), dx(nx), dw(nw), db(channels);
    // The forward's GEMM alone, on a whole-batch im2col buffer.
    std::vector<float> col(static_cast<size_t>(CK * batch * To)), ybuf(static_cast<size_t>(channels * batch * To));
    mf::conv1d_im2col(col.data(), x.data(), g, 0, batch);
    const double gflop = 2.0 * channels * CK * batch * To * 1e-9;
    for (int threads : args.threads) {
      mf::set_num_threads(threads);
      const auto fwd = mf::bench::time_repeats(args.repeats, [&] {
        mf::conv1d_forward(y.data(), x.data(), w.data(), b.data(), g, ws.data());
      });
      const auto gemm_only = mf::bench::time_repeats(args.repeats, [&] {
        mf::gemm(false, false, channels, batch * To, CK, 1.0f, w.data(), CK, col.data(), batch * To, 0.0f, ybuf.data(),
                 batch * To);
      });
      // The alternative that needs no permutes: one GEMM per sample ([C_out, C_in*K] x [C_in*K, T_out]).
      const auto per_sample = mf::bench::time_repeats(args.repeats, [&] {
        for (int64_t n = 0; n < batch; ++n) {
          mf::conv1d_im2col(col.data(), x.data(), g, n, 1);
          mf::gemm(false, false, channels, To, CK, 1.0f, w.data(), CK, col.data(), To, 0.0f,
                   y.data() + n * channels * To, To);
        }
      });
      const auto bwd_in = mf::bench::time_repeats(args.repeats, [&] {
        mf::conv1d_backward_input(dx.data(), dy.data(), w.data(), g, ws.data());
      });
      const auto bwd_w = mf::bench::time_repeats(args.repeats, [&] {
        mf::conv1d_backward_weight(dw.data(), db.data(), dy.data(), x.data(), g, ws.data());
      });
      if (args.json) {
        std::printf(
            "{\"suite\": \"conv1d\", \"layer\": \"%s\", \"batch\": %lld, \"channels\": %lld, \"T\": %lld, \"K\": %lld, "
            "\"stride\": %lld, \"dilation\": %lld, \"threads\": %d, \"isa\": \"%s\", \"forward_ms\": %.3f, "
            "\"forward_min_ms\": %.3f, \"gemm_only_ms\": %.3f, \"gemm_only_min_ms\": %.3f, \"per_sample_ms\": %.3f, "
            "\"backward_input_ms\": %.3f, \"backward_weight_ms\": %.3f, \"gflop\": %.4f}\n",
            L.name, static_cast<long long>(batch), static_cast<long long>(channels), static_cast<long long>(L.length),
            static_cast<long long>(L.kernel_size), static_cast<long long>(L.stride),
            static_cast<long long>(L.dilation), threads, mf::isa_name(mf::active_isa()), fwd.median_ms, fwd.min_ms,
            gemm_only.median_ms, gemm_only.min_ms, per_sample.median_ms, bwd_in.median_ms, bwd_w.median_ms, gflop);
      } else {
        std::printf("%-11s T=%-2lld K=%lld s=%lld d=%lld  %d thr | fwd %7.2f [min %7.2f] | gemm alone %7.2f [min %7.2f] "
                    "| per-sample %7.2f | bwd-in %7.2f (%5.1f) | bwd-w %7.2f (%5.1f)\n",
                    L.name, static_cast<long long>(L.length), static_cast<long long>(L.kernel_size),
                    static_cast<long long>(L.stride), static_cast<long long>(L.dilation), threads, fwd.median_ms,
                    fwd.min_ms, gemm_only.median_ms, gemm_only.min_ms, per_sample.median_ms, bwd_in.median_ms,
                    gflop / bwd_in.median_ms * 1e3, bwd_w.median_ms, gflop / bwd_w.median_ms * 1e3);
      }
    }
  }
  return status;
}

}  // namespace

MF_REGISTER_SUITE("conv1d", "conv1d forward/backward kernels at the VQ-VAE shapes vs the GEMM alone", run_conv1d);

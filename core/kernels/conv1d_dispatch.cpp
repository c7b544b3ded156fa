// conv1d (im2col + GEMM, chunked over samples) and nearest x2 upsampling kernels; see
// core/kernels/conv1d.h for the method, the layouts and why. Compiled once: the arithmetic is in
// mf::gemm, which dispatches on the ISA itself; the loops here are copies, permutes and sums. The
// three GEMMs (forward, input and weight gradients) go through layer_gemm: fp32, or bf16 operands
// with fp32 accumulation under a bf16 layer precision (core/precision.h).
#include "core/kernels/conv1d.h"

#include <algorithm>
#include <cstring>

#include "core/kernels/gemm.h"
#include "core/parallel.h"

namespace mf {

namespace {

// Columns per GEMM chunk the sample chunking aims for (see conv1d.h: large enough that the GEMM
// runs at full speed, small enough that col + ybuf stay ~10 MB at C = 512, K = 4).
constexpr int64_t kChunkColumns = 1024;

// Valid output range [t_begin, t_end) of tap offset `off` = k*d - p: those t with
// 0 <= t*s + off < T (outside it the tap reads zero padding).
struct TapRange {
  int64_t begin, end;
};
inline TapRange tap_range(int64_t off, const Conv1dGeometry& g, int64_t To) {
  const int64_t s = g.stride;
  int64_t begin = off >= 0 ? 0 : (-off + s - 1) / s;
  const int64_t rest = g.in_length - off;  // t*s < rest
  int64_t end = rest <= 0 ? 0 : (rest + s - 1) / s;
  begin = std::min(begin, To);
  end = std::clamp(end, begin, To);
  return {begin, end};
}

// The 1x1 conv without padding or stride: col of one sample is x[n] itself ([C_in, T], T_out = T).
inline bool is_pointwise(const Conv1dGeometry& g) {
  return g.kernel_size == 1 && g.stride == 1 && g.padding == 0;
}

// dst[co, n*To + t] = src[n0 + n, co, t]:  dst [C, nb*To], src [N, C, To].
template <class T>
void gather_channel_major(T* dst, const T* src, int64_t C, int64_t To, int64_t n0, int64_t nb) {
  const int64_t cols = nb * To;
  parallel_for(C, worth_parallel(C * cols), [&](int64_t c) {
    for (int64_t n = 0; n < nb; ++n) std::memcpy(dst + c * cols + n * To, src + ((n0 + n) * C + c) * To, sizeof(T) * To);
  });
}

// The workspace's two blocks: col [C_in*K, nb_max*To] (im2col of a chunk, or its gradient), then
// rows [C_out, nb_max*To] (the chunk's output or output gradient, channel-major).
template <class T>
struct ChunkWorkspace {
  T* col;
  T* rows;
};
template <class T>
ChunkWorkspace<T> split_workspace(T* workspace, const Conv1dGeometry& g) {
  return {workspace, workspace + g.in_channels * g.kernel_size * g.chunk_samples() * g.out_length()};
}

// f(n0, nb) for the sample chunks [n0, n0 + nb) of the batch, nb <= chunk_samples(), in order.
template <class F>
void for_each_sample_chunk(const Conv1dGeometry& g, F&& f) {
  const int64_t nb_max = g.chunk_samples();
  for (int64_t n0 = 0; n0 < g.batch; n0 += nb_max) f(n0, std::min(nb_max, g.batch - n0));
}

// dy's chunk [n0, n0 + nb) as [C_out, nb*To]: dy[n0] itself for one sample, else gathered into buf.
template <class T>
const T* channel_major_dy(T* buf, const T* dy, const Conv1dGeometry& g, int64_t n0, int64_t nb) {
  const int64_t Co = g.out_channels, To = g.out_length();
  if (nb == 1) return dy + n0 * Co * To;
  gather_channel_major(buf, dy, Co, To, n0, nb);
  return buf;
}

}  // namespace

int64_t Conv1dGeometry::chunk_samples() const {
  const int64_t To = std::max<int64_t>(out_length(), 1);
  return std::max<int64_t>(1, std::min<int64_t>(batch, kChunkColumns / To));
}

int64_t conv1d_workspace_size(const Conv1dGeometry& g) {
  return (g.in_channels * g.kernel_size + g.out_channels) * g.chunk_samples() * g.out_length();
}

template <class T>
void conv1d_im2col(T* col, const T* x, const Conv1dGeometry& g, int64_t n0, int64_t nb) {
  const int64_t To = g.out_length(), K = g.kernel_size, Ci = g.in_channels, Tin = g.in_length;
  const int64_t rows = Ci * K, cols = nb * To, s = g.stride;
  parallel_for(rows, worth_parallel(rows * cols), [&](int64_t r) {
    const int64_t ci = r / K, k = r % K;
    const int64_t off = k * g.dilation - g.padding;
    const TapRange tr = tap_range(off, g, To);
    for (int64_t n = 0; n < nb; ++n) {
      T* dst = col + r * cols + n * To;           // [To]
      const T* src = x + ((n0 + n) * Ci + ci) * Tin;  // [T]
      std::fill(dst, dst + tr.begin, T(0));
      if (s == 1) {
        std::memcpy(dst + tr.begin, src + tr.begin + off, sizeof(T) * (tr.end - tr.begin));
      } else {
        for (int64_t t = tr.begin; t < tr.end; ++t) dst[t] = src[t * s + off];
      }
      std::fill(dst + tr.end, dst + To, T(0));
    }
  });
}

template <class T>
void conv1d_col2im(T* dx, const T* col, const Conv1dGeometry& g, int64_t n0, int64_t nb) {
  const int64_t To = g.out_length(), K = g.kernel_size, Ci = g.in_channels, Tin = g.in_length;
  const int64_t cols = nb * To, s = g.stride;
  // One (sample, input channel) row of dx per iteration: threads never share an output row; the
  // taps are added in k order, the same for any thread count.
  parallel_for(nb * Ci, worth_parallel(Ci * K * cols), [&](int64_t row) {
    const int64_t n = row / Ci, ci = row % Ci;
    T* dst = dx + ((n0 + n) * Ci + ci) * Tin;  // [T]
    for (int64_t k = 0; k < K; ++k) {
      const int64_t off = k * g.dilation - g.padding;
      const TapRange tr = tap_range(off, g, To);
      const T* src = col + (ci * K + k) * cols + n * To;  // [To]
      for (int64_t t = tr.begin; t < tr.end; ++t) dst[t * s + off] += src[t];
    }
  });
}

namespace {

// x's chunk [n0, n0 + nb) as the im2col matrix [C_in*K, nb*To]: x[n0] itself for a pointwise conv
// of one sample, else conv1d_im2col into col.
template <class T>
const T* im2col_chunk(T* col, const T* x, const Conv1dGeometry& g, int64_t n0, int64_t nb) {
  if (is_pointwise(g) && nb == 1) return x + n0 * g.in_channels * g.in_length;
  conv1d_im2col(col, x, g, n0, nb);
  return col;
}

}  // namespace

template <class T>
void conv1d_forward(T* y, const T* x, const T* w, const T* bias, const Conv1dGeometry& g, T* workspace) {
  const int64_t To = g.out_length(), CK = g.in_channels * g.kernel_size, Co = g.out_channels;
  const ChunkWorkspace<T> ws = split_workspace(workspace, g);
  for_each_sample_chunk(g, [&](int64_t n0, int64_t nb) {
    const int64_t cols = nb * To;
    const T* B = im2col_chunk(ws.col, x, g, n0, nb);
    // With one sample per chunk the rows block's layout [C_out, To] is y[n0]'s: write there directly.
    T* Y = nb == 1 ? y + n0 * Co * To : ws.rows;
    layer_gemm(false, false, Co, cols, CK, T(1), w, CK, B, cols, T(0), Y, cols);
    // y[n0 + n, co, :] = Y[co, n*To : (n+1)*To] + bias[co]
    parallel_for(Co, worth_parallel(Co * cols), [&](int64_t co) {
      const T b = bias ? bias[co] : T(0);
      for (int64_t n = 0; n < nb; ++n) {
        T* dst = y + ((n0 + n) * Co + co) * To;
        const T* src = Y + co * cols + n * To;
        if (dst != src) std::memcpy(dst, src, sizeof(T) * To);
        if (bias)
          for (int64_t t = 0; t < To; ++t) dst[t] += b;
      }
    });
  });
}

template <class T>
void conv1d_backward_input(T* dx, const T* dy, const T* w, const Conv1dGeometry& g, T* workspace) {
  const int64_t To = g.out_length(), CK = g.in_channels * g.kernel_size, Co = g.out_channels;
  const ChunkWorkspace<T> ws = split_workspace(workspace, g);
  for_each_sample_chunk(g, [&](int64_t n0, int64_t nb) {
    const int64_t cols = nb * To;
    const T* DY = channel_major_dy(ws.rows, dy, g, n0, nb);
    if (is_pointwise(g) && nb == 1) {
      // dx[n0] [C_in, T] += w^T [C_in, C_out] · dy[n0] [C_out, T]
      layer_gemm(true, false, g.in_channels, cols, Co, T(1), w, CK, DY, cols, T(1), dx + n0 * g.in_channels * g.in_length,
           cols);
    } else {
      // col [C_in*K, cols] = w^T · dy chunk, then scatter-add into dx
      layer_gemm(true, false, CK, cols, Co, T(1), w, CK, DY, cols, T(0), ws.col, cols);
      conv1d_col2im(dx, ws.col, g, n0, nb);
    }
  });
}

template <class T>
void conv1d_backward_weight(T* dw, T* dbias, const T* dy, const T* x, const Conv1dGeometry& g, T* workspace) {
  const int64_t To = g.out_length(), CK = g.in_channels * g.kernel_size, Co = g.out_channels;
  if (dbias) {
    // dbias[co] += sum over (n, t) in that order, one channel per iteration.
    parallel_for(Co, worth_parallel(Co * g.batch * To), [&](int64_t co) {
      T acc = 0;
      for (int64_t n = 0; n < g.batch; ++n) {
        const T* row = dy + (n * Co + co) * To;
        for (int64_t t = 0; t < To; ++t) acc += row[t];
      }
      dbias[co] += acc;
    });
  }
  if (!dw) return;
  const ChunkWorkspace<T> ws = split_workspace(workspace, g);
  for_each_sample_chunk(g, [&](int64_t n0, int64_t nb) {
    const int64_t cols = nb * To;
    const T* DY = channel_major_dy(ws.rows, dy, g, n0, nb);
    const T* B = im2col_chunk(ws.col, x, g, n0, nb);
    // dw [C_out, C_in*K] += dy chunk [C_out, cols] · col^T; chunks accumulate in sample order.
    layer_gemm(false, true, Co, CK, cols, T(1), DY, cols, B, cols, T(1), dw, CK);
  });
}

template <class T>
void upsample_nearest_x2_forward(T* y, const T* x, int64_t rows, int64_t length) {
  parallel_for(rows, worth_parallel(rows * length), [&](int64_t r) {
    const T* src = x + r * length;
    T* dst = y + r * 2 * length;
    for (int64_t t = 0; t < length; ++t) dst[2 * t] = dst[2 * t + 1] = src[t];
  });
}

template <class T>
void upsample_nearest_x2_backward(T* dx, const T* dy, int64_t rows, int64_t length) {
  parallel_for(rows, worth_parallel(rows * length), [&](int64_t r) {
    const T* src = dy + r * 2 * length;
    T* dst = dx + r * length;
    for (int64_t t = 0; t < length; ++t) dst[t] += src[2 * t] + src[2 * t + 1];
  });
}

#define MF_CONV1D_INSTANTIATE(T)                                                                         \
  template void conv1d_im2col<T>(T*, const T*, const Conv1dGeometry&, int64_t, int64_t);                 \
  template void conv1d_col2im<T>(T*, const T*, const Conv1dGeometry&, int64_t, int64_t);                 \
  template void conv1d_forward<T>(T*, const T*, const T*, const T*, const Conv1dGeometry&, T*);          \
  template void conv1d_backward_input<T>(T*, const T*, const T*, const Conv1dGeometry&, T*);             \
  template void conv1d_backward_weight<T>(T*, T*, const T*, const T*, const Conv1dGeometry&, T*);        \
  template void upsample_nearest_x2_forward<T>(T*, const T*, int64_t, int64_t);                          \
  template void upsample_nearest_x2_backward<T>(T*, const T*, int64_t, int64_t);
MF_CONV1D_INSTANTIATE(float)
MF_CONV1D_INSTANTIATE(double)
#undef MF_CONV1D_INSTANTIATE

}  // namespace mf

// 1-D convolution and nearest x2 upsampling kernels (the VQ-VAE encoder/decoder layers), as pure
// functions over raw row-major pointers. They know nothing of tensors or the tape; core/ops/conv.cpp
// wraps them as autograd ops, tests and benchmarks call them directly.
//
// Layouts (PyTorch's):  x [N, C_in, T]   w [C_out, C_in, K]   bias [C_out]   y [N, C_out, T_out]
//   y[n, co, t] = bias[co] + sum_{ci, k} w[co, ci, k] * x[n, ci, t*s - p + k*d]   (zero outside [0, T))
//   T_out = floor((T + 2p - d(K-1) - 1) / s) + 1           (torch.nn.functional.conv1d, groups = 1)
//
// Method: im2col + one large GEMM per chunk of samples (mf::gemm does the arithmetic):
//   col[ci*K + k, n*T_out + t] = x[n, ci, t*s - p + k*d]       col  [C_in*K, nb*T_out]
//   ybuf = w · col                                             ybuf [C_out, nb*T_out]  (w as [C_out, C_in*K])
//   y[n, co, t] = ybuf[co, n*T_out + t] + bias[co]             (a permute of T_out-long rows)
// backward input:  dcol = w^T · dybuf,  dx += col2im(dcol)     (GEMM trans_a flag, no transposed copy)
// backward weight: dw += dybuf · col^T,  dbias += sum_{n,t} dy (GEMM trans_b flag, beta = 1)
// Samples are processed in chunks of nb = max(1, min(N, 1024 / T_out)) so the workspace stays
// bounded (~10 MB at C = 512, K = 4) while each GEMM stays large (>= 1024 columns when N allows).
//
// Why this and not the alternatives (forward, N = 64, C_in = C_out = 512; ms):
// (a) OpenBLAS sgemm as the GEMM, one AMD EPYC core, standalone experiment:
//   T=32 K=3 d=1:  GEMM alone 34.9 | im2col+GEMM+permute 37.3 | chunked (1024 cols) 39.3 | per-sample GEMMs 42.3
//   T=32 K=4 s=2:  GEMM alone 22.7 | 24.5 | 24.5 | 31.1
//   T=8  K=3 d=9:  GEMM alone  8.5 |  9.3 |  9.2 | 14.3
//   T=8  K=1:      GEMM alone  2.9 |  3.2 |  3.2 |  4.6   (per-sample = no copies at all)
// (b) mf::gemm (packed AVX-512), `moreflow-bench conv1d --threads 1`, min of 11, on a shared
//   2-core machine under load ~12 (so +-20 % noise; 2-thread numbers were not meaningful there):
//   res T=32 K=3 d=1: GEMM alone 67.8 | this kernel 73.6 | per-sample 141 (median)
//   down T=32 K=4 s=2: 51.9 | 60.7 | 307;   down T=16: 28.4 | 27.9 | 294;   pointwise T=16: 12.3 | 13.2 | 56
// The copies cost 5-20 %. Per-sample GEMMs (no permutes, N_gemm = T_out = 8..32) lose 15-70 %
// with OpenBLAS and 2-10x with mf::gemm, which re-packs the whole weight matrix for every sample.
// Chunking costs no more than the noise (0-5 %) and caps the workspace. Per-tap GEMMs on
// shifted time-major views (no im2col) only work for stride 1 and waste (K-1)d/(T+2p) of the
// columns on the padding gaps between samples (70 % at T=8, d=9), so they were not used. The 1x1
// conv (K=1, s=1, p=0) is the same path with no tap expansion: col is x with its [N, C] axes
// swapped (one memcpy per row) and then one straight GEMM; when a chunk holds one sample (N = 1
// or T_out >= 1024) the permutes are identities and are skipped (x and y are used in place).
//
// Determinism: every loop here splits independent outputs across threads (im2col rows, col2im
// (sample, input channel) rows, permute rows, bias channels); the weight-gradient sum over the batch happens in
// the GEMM's K loop (fixed order) and across chunks in chunk order (chunk size does not depend on
// the thread count), so results are bit-identical for any OpenMP thread count.
//
// Not here: groups, padding modes other than zeros, dilation/stride < 1 (the op checks arguments).
#pragma once
#include <cstdint>

namespace mf {

// Sizes of one conv1d call (everything the kernels need besides the pointers).
struct Conv1dGeometry {
  int64_t batch = 1;         // N
  int64_t in_channels = 1;   // C_in
  int64_t out_channels = 1;  // C_out
  int64_t in_length = 1;     // T
  int64_t kernel_size = 1;   // K
  int64_t stride = 1;        // s >= 1
  int64_t padding = 0;       // p >= 0, zeros on both sides
  int64_t dilation = 1;      // d >= 1
  // floor((T + 2p - d(K-1) - 1) / s) + 1; may be <= 0 for invalid geometries (the op rejects them).
  int64_t out_length() const {
    const int64_t span = in_length + 2 * padding - dilation * (kernel_size - 1) - 1;
    return span < 0 ? 0 : span / stride + 1;
  }
  // Samples per GEMM chunk (see the header comment).
  int64_t chunk_samples() const;
};

// Elements of scratch memory (of the kernel's scalar type) the three kernels below need:
// (C_in*K + C_out) * chunk_samples() * T_out. Callers allocate it once per call (BufferPool).
int64_t conv1d_workspace_size(const Conv1dGeometry& g);

// y = conv1d(x, w) + bias.   y [N, C_out, T_out] (overwritten), x [N, C_in, T], w [C_out, C_in, K],
// bias [C_out] or null, workspace [conv1d_workspace_size(g)].
template <class T>
void conv1d_forward(T* y, const T* x, const T* w, const T* bias, const Conv1dGeometry& g, T* workspace);

// dx += d/dx of <dy, conv1d(x, w)>:  dx[n, ci, t*s - p + k*d] += sum_co w[co, ci, k] * dy[n, co, t].
// dx [N, C_in, T] (accumulated), dy [N, C_out, T_out], w [C_out, C_in, K].
template <class T>
void conv1d_backward_input(T* dx, const T* dy, const T* w, const Conv1dGeometry& g, T* workspace);

// dw[co, ci, k] += sum_{n,t} dy[n, co, t] * x[n, ci, t*s - p + k*d];  dbias[co] += sum_{n,t} dy[n, co, t].
// dw [C_out, C_in, K] or null, dbias [C_out] or null (both accumulated), dy [N, C_out, T_out],
// x [N, C_in, T].
template <class T>
void conv1d_backward_weight(T* dw, T* dbias, const T* dy, const T* x, const Conv1dGeometry& g, T* workspace);

// im2col of samples [n0, n0 + nb):  col[ci*K + k, (n - n0)*T_out + t] = x[n, ci, t*s - p + k*d] (0 outside).
// col [C_in*K, nb*T_out] (overwritten), x [N, C_in, T].
template <class T>
void conv1d_im2col(T* col, const T* x, const Conv1dGeometry& g, int64_t n0, int64_t nb);

// Adjoint of conv1d_im2col:  dx[n, ci, t*s - p + k*d] += col[ci*K + k, (n - n0)*T_out + t].
template <class T>
void conv1d_col2im(T* dx, const T* col, const Conv1dGeometry& g, int64_t n0, int64_t nb);

// --- nearest-neighbour upsampling by 2 along time (torch nn.Upsample(scale_factor=2, mode='nearest')) ---

// y[r, 2t] = y[r, 2t+1] = x[r, t].   y [rows, 2*length] (overwritten), x [rows, length].
template <class T>
void upsample_nearest_x2_forward(T* y, const T* x, int64_t rows, int64_t length);
// dx[r, t] += dy[r, 2t] + dy[r, 2t+1].   dx [rows, length] (accumulated), dy [rows, 2*length].
template <class T>
void upsample_nearest_x2_backward(T* dx, const T* dy, int64_t rows, int64_t length);

// --- naive references (direct loops over the definition; what the fast path is tested against) ---

// y = conv1d(x, w) + bias, straight from the definition above (y overwritten).
template <class T>
void conv1d_forward_reference(T* y, const T* x, const T* w, const T* bias, const Conv1dGeometry& g) {
  const int64_t To = g.out_length();
  for (int64_t n = 0; n < g.batch; ++n)
    for (int64_t co = 0; co < g.out_channels; ++co)
      for (int64_t t = 0; t < To; ++t) {
        T acc = bias ? bias[co] : T(0);
        for (int64_t ci = 0; ci < g.in_channels; ++ci)
          for (int64_t k = 0; k < g.kernel_size; ++k) {
            const int64_t ti = t * g.stride - g.padding + k * g.dilation;
            if (ti < 0 || ti >= g.in_length) continue;
            acc += w[(co * g.in_channels + ci) * g.kernel_size + k] * x[(n * g.in_channels + ci) * g.in_length + ti];
          }
        y[(n * g.out_channels + co) * To + t] = acc;
      }
}

// dx += ... (definition as conv1d_backward_input).
template <class T>
void conv1d_backward_input_reference(T* dx, const T* dy, const T* w, const Conv1dGeometry& g) {
  const int64_t To = g.out_length();
  for (int64_t n = 0; n < g.batch; ++n)
    for (int64_t co = 0; co < g.out_channels; ++co)
      for (int64_t t = 0; t < To; ++t) {
        const T d = dy[(n * g.out_channels + co) * To + t];
        for (int64_t ci = 0; ci < g.in_channels; ++ci)
          for (int64_t k = 0; k < g.kernel_size; ++k) {
            const int64_t ti = t * g.stride - g.padding + k * g.dilation;
            if (ti < 0 || ti >= g.in_length) continue;
            dx[(n * g.in_channels + ci) * g.in_length + ti] += w[(co * g.in_channels + ci) * g.kernel_size + k] * d;
          }
      }
}

// dw += ..., dbias += ... (definition as conv1d_backward_weight).
template <class T>
void conv1d_backward_weight_reference(T* dw, T* dbias, const T* dy, const T* x, const Conv1dGeometry& g) {
  const int64_t To = g.out_length();
  for (int64_t n = 0; n < g.batch; ++n)
    for (int64_t co = 0; co < g.out_channels; ++co)
      for (int64_t t = 0; t < To; ++t) {
        const T d = dy[(n * g.out_channels + co) * To + t];
        if (dbias) dbias[co] += d;
        if (!dw) continue;
        for (int64_t ci = 0; ci < g.in_channels; ++ci)
          for (int64_t k = 0; k < g.kernel_size; ++k) {
            const int64_t ti = t * g.stride - g.padding + k * g.dilation;
            if (ti < 0 || ti >= g.in_length) continue;
            dw[(co * g.in_channels + ci) * g.kernel_size + k] += d * x[(n * g.in_channels + ci) * g.in_length + ti];
          }
      }
}

}  // namespace mf

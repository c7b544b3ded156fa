// matmul, bmm and linear: operand description (strides -> GEMM flags), the forward GEMMs and the
// backward closures, side by side. See core/ops/linalg.h for the semantics.
#include "core/ops/linalg.h"

#include <algorithm>
#include <cstring>
#include <string>

#include "core/autograd.h"
#include "core/kernels/gemm.h"
#include "core/parallel.h"

namespace mf {

namespace {

// Below this many multiply-adds per GEMM, a batch of GEMMs is split across threads (each GEMM
// then runs on its own thread; OpenMP does not nest), since one such GEMM cannot keep the pool
// busy (attention: [L, 64] x [64, L] per head). Results do not change: gemm is bit-identical for
// any thread count and every batch element writes its own output.
constexpr int64_t kSmallGemmMacs = int64_t{1} << 18;

// A tensor t [..., rows, cols] read in place as a batch of GEMM operands:
//   element (b, i, j) = data[b*batch_stride + i*ld + j]    (trans == false: stored [rows, cols])
//   element (b, i, j) = data[b*batch_stride + j*ld + i]    (trans == true:  stored [cols, rows])
template <class T>
struct MatrixView {
  const T* data = nullptr;
  int64_t batch = 1, rows = 0, cols = 0;
  int64_t batch_stride = 0;  // elements between consecutive batch matrices
  int64_t ld = 1;            // leading dimension of the stored matrix
  bool trans = false;
  // The batch folds into the rows: one [batch*rows, cols] matrix with leading dimension ld.
  bool rows_foldable() const { return !trans && (batch == 1 || batch_stride == rows * ld); }
  const T* matrix(int64_t b) const { return data + b * batch_stride; }
};

// Describes t (>= 2-D) as a MatrixView without copying. False when its strides have no such
// form (the caller then uses t.contiguous(), which always has one).
template <class T>
bool describe_matrix(const BasicTensor<T>& t, MatrixView<T>* v) {
  const int nd = t.ndim();
  const Shape& sh = t.shape();
  const Shape& st = t.strides();
  v->data = t.data();
  v->rows = sh[nd - 2];
  v->cols = sh[nd - 1];
  // Batch dims (size-1 dims ignored) must collapse to one uniform stride.
  int64_t batch = 1, batch_stride = 0;
  bool have_batch_dim = false;
  for (int d = nd - 3; d >= 0; --d) {
    if (sh[d] == 1) continue;
    if (!have_batch_dim) {
      batch_stride = st[d];
      have_batch_dim = true;
    } else if (st[d] != batch_stride * batch) {
      return false;
    }
    batch *= sh[d];
  }
  v->batch = batch;
  v->batch_stride = have_batch_dim ? batch_stride : v->rows * v->cols;
  if (t.numel() == 0) {  // nothing is read: any valid description
    v->trans = false;
    v->ld = std::max<int64_t>(v->cols, 1);
    return true;
  }
  const int64_t row_stride = st[nd - 2], col_stride = st[nd - 1];
  const int64_t min_ld_plain = std::max<int64_t>(v->cols, 1), min_ld_trans = std::max<int64_t>(v->rows, 1);
  if (v->cols == 1 || col_stride == 1) {
    v->trans = false;
    v->ld = v->rows <= 1 ? min_ld_plain : row_stride;
    if (v->ld >= min_ld_plain) return true;
  }
  if (v->rows == 1 || row_stride == 1) {
    v->trans = true;
    v->ld = v->cols <= 1 ? min_ld_trans : col_stride;
    if (v->ld >= min_ld_trans) return true;
  }
  return false;
}

// t itself when it can be read in place as a GEMM operand, else its contiguous copy; *v describes
// the returned tensor.
template <class T>
BasicTensor<T> as_gemm_operand(const BasicTensor<T>& t, MatrixView<T>* v) {
  if (describe_matrix(t, v)) return t;
  BasicTensor<T> c = t.contiguous();
  describe_matrix(c, v);  // always succeeds for a contiguous tensor
  return c;
}

// Runs f(i) for i in [0, batch): split across threads when each GEMM is small, else in order
// (each GEMM then uses the whole pool).
template <class F>
void for_each_batch(int64_t batch, int64_t macs_per_item, const F& f) {
  if (batch > 1 && macs_per_item < kSmallGemmMacs && worth_parallel(batch * macs_per_item)) {
    parallel_for(batch, true, [&](int64_t i) { f(i); });
  } else {
    for (int64_t i = 0; i < batch; ++i) f(i);
  }
}

// C[M, N] = op(A) op(B) + bias[n] (bias may be null). float: gemm_ex's bias epilogue, in the layer
// precision (core/precision.h; linear is a layer, matmul / bmm are not and stay fp32).
void gemm_plus_bias(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* B,
                    int64_t ldb, float* C, int64_t ldc, const float* bias) {
  layer_gemm(ta, tb, M, N, K, 1.0f, A, lda, B, ldb, 0.0f, C, ldc, bias ? Epilogue::Bias : Epilogue::None, bias);
}
// double (gradient checks): gemm_ex is float-only, the bias is added after.
void gemm_plus_bias(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const double* A, int64_t lda,
                    const double* B, int64_t ldb, double* C, int64_t ldc, const double* bias) {
  gemm(ta, tb, M, N, K, 1.0, A, lda, B, ldb, 0.0, C, ldc);
  if (!bias) return;
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) C[i * ldc + j] += bias[j];
}

// dbias[j] += sum_r g[r, j]   (g [rows, cols]); each column summed in ascending r for any thread count.
template <class T>
void add_column_sums(T* dbias, const T* g, int64_t rows, int64_t cols) {
  constexpr int64_t kBlock = 64;
  const int64_t nblocks = (cols + kBlock - 1) / kBlock;
  parallel_for(nblocks, nblocks > 1 && worth_parallel(rows * cols), [&](int64_t blk) {
    const int64_t j0 = blk * kBlock, j1 = std::min(cols, j0 + kBlock);
    T acc[kBlock] = {};
    for (int64_t r = 0; r < rows; ++r) {
      const T* row = g + r * cols;
      for (int64_t j = j0; j < j1; ++j) acc[j - j0] += row[j];
    }
    for (int64_t j = j0; j < j1; ++j) dbias[j] += acc[j - j0];
  });
}

template <class T>
BasicTensor<T> matmul_impl(const char* op, const BasicTensor<T>& a_in, const BasicTensor<T>& b_in) {
  if (!a_in.defined() || !b_in.defined()) throw ShapeError(std::string(op) + ": a and b must be defined tensors");
  if (a_in.ndim() < 2 || b_in.ndim() < 2)
    throw_shape_error(op, "a [..., M, K] and b [..., K, N] need at least 2 dims", a_in.shape(), b_in.shape());
  const bool shared_b = b_in.ndim() == 2;
  if (!shared_b) {
    if (b_in.ndim() != a_in.ndim())
      throw_shape_error(op, "b must be 2-D [K, N] or have a's batch dims", a_in.shape(), b_in.shape());
    for (int d = 0; d < a_in.ndim() - 2; ++d)
      if (a_in.size(d) != b_in.size(d)) throw_shape_error(op, "batch dims differ", a_in.shape(), b_in.shape());
  }
  if (a_in.size(-1) != b_in.size(-2))
    throw_shape_error(op, "inner dims differ: a [..., M, K] vs b [..., K, N]", a_in.shape(), b_in.shape());

  MatrixView<T> va, vb;
  const BasicTensor<T> a = as_gemm_operand(a_in, &va);  // [..., M, K]
  const BasicTensor<T> b = as_gemm_operand(b_in, &vb);  // [..., K, N] or [K, N]
  const int64_t batch = va.batch, M = va.rows, K = va.cols, N = vb.cols;
  Shape out_shape = a.shape();
  out_shape[out_shape.ndim - 1] = N;
  BasicTensor<T> y = BasicTensor<T>::empty(out_shape);  // [..., M, N]
  T* yp = y.data();

  if (K == 0) {
    std::memset(yp, 0, sizeof(T) * y.numel());
  } else if (y.numel() > 0) {
    if (shared_b && va.rows_foldable()) {
      // One GEMM: [batch*M, K] · [K, N].
      gemm(false, vb.trans, batch * M, N, K, T(1), va.data, va.ld, vb.data, vb.ld, T(0), yp, N);
    } else {
      for_each_batch(batch, M * N * K, [&](int64_t i) {
        gemm(va.trans, vb.trans, M, N, K, T(1), va.matrix(i), va.ld, shared_b ? vb.data : vb.matrix(i), vb.ld, T(0),
             yp + i * M * N, N);
      });
    }
  }

  if (needs_grad(a, b)) {
    attach_grad_fn(y, op, {a, b}, [a, b, shared_b](const BasicTensor<T>& g) {
      MatrixView<T> va, vb;
      describe_matrix(a, &va);
      describe_matrix(b, &vb);
      const int64_t batch = va.batch, M = va.rows, K = va.cols, N = vb.cols;
      if (K == 0 || batch * M * N == 0) return;
      const T* gp = g.data();  // [batch, M, N]
      if (T* da = grad_buffer(a)) {
        // da_i [M, K] += g_i [M, N] · op(b_i)^T
        if (shared_b) {
          gemm(false, !vb.trans, batch * M, K, N, T(1), gp, N, vb.data, vb.ld, T(1), da, K);
        } else {
          for_each_batch(batch, M * N * K, [&](int64_t i) {
            gemm(false, !vb.trans, M, K, N, T(1), gp + i * M * N, N, vb.matrix(i), vb.ld, T(1), da + i * M * K, K);
          });
        }
      }
      if (T* db = grad_buffer(b)) {
        // db_i [K, N] += op(a_i)^T [K, M] · g_i [M, N]; a shared b sums over i in batch order.
        if (shared_b && va.rows_foldable()) {
          gemm(true, false, K, N, batch * M, T(1), va.data, va.ld, gp, N, T(1), db, N);
        } else if (shared_b) {
          for (int64_t i = 0; i < batch; ++i)
            gemm(!va.trans, false, K, N, M, T(1), va.matrix(i), va.ld, gp + i * M * N, N, T(1), db, N);
        } else {
          for_each_batch(batch, M * N * K, [&](int64_t i) {
            gemm(!va.trans, false, K, N, M, T(1), va.matrix(i), va.ld, gp + i * M * N, N, T(1), db + i * K * N, N);
          });
        }
      }
    });
  }
  return y;
}

// x [..., in] as a row matrix [R, in]: in place when its rows are uniformly strided (or it is a
// 2-D transposed view), else its contiguous copy. *v describes the returned tensor with batch 1.
template <class T>
BasicTensor<T> as_row_matrix(const BasicTensor<T>& x, MatrixView<T>* v) {
  const int64_t in = x.size(-1);
  int64_t R = 1;  // product of the leading dims
  for (int d = 0; d + 1 < x.ndim(); ++d) R *= x.size(d);
  BasicTensor<T> xm = x.ndim() == 1 ? x.contiguous() : x;
  bool ok = false;
  if (xm.ndim() == 1) {
    v->data = xm.data();
    v->batch = 1;
    v->rows = 1;
    v->cols = in;
    v->ld = std::max<int64_t>(in, 1);
    v->trans = false;
    ok = true;
  } else if (describe_matrix(xm, v) && (v->rows_foldable() || v->batch == 1)) {
    ok = true;
  }
  if (!ok) {
    xm = x.contiguous();
    if (xm.ndim() == 1) return as_row_matrix(xm, v);
    describe_matrix(xm, v);
  }
  v->rows = R;  // the batch folded into the rows (rows_foldable, or batch == 1)
  v->batch = 1;
  v->batch_stride = 0;
  return xm;
}

}  // namespace

template <class T>
BasicTensor<T> matmul(const BasicTensor<T>& a, const BasicTensor<T>& b) {
  return matmul_impl("matmul", a, b);
}

template <class T>
BasicTensor<T> bmm(const BasicTensor<T>& a, const BasicTensor<T>& b) {
  if (!a.defined() || !b.defined()) throw ShapeError("bmm: a and b must be defined tensors");
  if (a.ndim() != 3 || b.ndim() != 3)
    throw_shape_error("bmm", "a [B, M, K] and b [B, K, N] must both be 3-D", a.shape(), b.shape());
  return matmul_impl("bmm", a, b);
}

template <class T>
BasicTensor<T> linear(const BasicTensor<T>& x_in, const BasicTensor<T>& w_in, const BasicTensor<T>& bias_in) {
  if (!x_in.defined() || !w_in.defined()) throw ShapeError("linear: x and weight must be defined tensors");
  if (x_in.ndim() < 1 || w_in.ndim() != 2)
    throw_shape_error("linear", "x must be [..., in] and weight [out, in]", x_in.shape(), w_in.shape());
  if (x_in.size(-1) != w_in.size(1))
    throw_shape_error("linear", "in features differ: x [..., in] vs weight [out, in]", x_in.shape(), w_in.shape());
  if (bias_in.defined() && (bias_in.ndim() != 1 || bias_in.size(0) != w_in.size(0)))
    throw_shape_error("linear", "bias must be [out] for weight [out, in]", bias_in.shape(), w_in.shape());

  MatrixView<T> vx, vw;
  const BasicTensor<T> x = as_row_matrix(x_in, &vx);  // [R, in] rows
  const BasicTensor<T> w = as_gemm_operand(w_in, &vw);  // [out, in]
  const BasicTensor<T> bias = bias_in.defined() ? bias_in.contiguous() : bias_in;  // [out] or undefined
  const int64_t R = vx.rows, in = vx.cols, out = vw.rows;
  Shape out_shape = x_in.shape();
  out_shape[out_shape.ndim - 1] = out;
  BasicTensor<T> y = BasicTensor<T>::empty(out_shape);  // [..., out]
  const T* bp = bias.defined() ? bias.data() : nullptr;
  if (in == 0) {
    for (int64_t r = 0; r < R; ++r)
      for (int64_t o = 0; o < out; ++o) y.data()[r * out + o] = bp ? bp[o] : T(0);
  } else if (R > 0 && out > 0) {
    // y [R, out] = x [R, in] · W^T + bias
    gemm_plus_bias(vx.trans, !vw.trans, R, out, in, vx.data, vx.ld, vw.data, vw.ld, y.data(), out, bp);
  }

  if (needs_grad(x, w, bias)) {
    // Saves x and W (their handles; no activations beyond the inputs).
    attach_grad_fn(y, "linear", {x, w, bias}, [x, w, bias](const BasicTensor<T>& g) {
      MatrixView<T> vx, vw;
      as_row_matrix(x, &vx);  // x was already in row form: returns x itself, no copy
      describe_matrix(w, &vw);
      const int64_t R = vx.rows, in = vx.cols, out = vw.rows;
      const T* gp = g.data();  // [R, out]
      if (R == 0 || out == 0) return;
      if (in > 0) {
        // dx [R, in] += g [R, out] · W [out, in]
        // (both in the layer precision: bf16 operands, fp32 accumulation into the fp32 gradients)
        if (T* dx = grad_buffer(x)) layer_gemm(false, vw.trans, R, in, out, T(1), gp, out, vw.data, vw.ld, T(1), dx, in);
        // dW [out, in] += g^T [out, R] · x [R, in]
        if (T* dw = grad_buffer(w)) layer_gemm(true, vx.trans, out, in, R, T(1), gp, out, vx.data, vx.ld, T(1), dw, in);
      }
      if (T* dbias = grad_buffer(bias)) add_column_sums(dbias, gp, R, out);
    });
  }
  return y;
}

#define MF_LINALG_INSTANTIATE(T)                                                           \
  template BasicTensor<T> matmul<T>(const BasicTensor<T>&, const BasicTensor<T>&);         \
  template BasicTensor<T> bmm<T>(const BasicTensor<T>&, const BasicTensor<T>&);            \
  template BasicTensor<T> linear<T>(const BasicTensor<T>&, const BasicTensor<T>&, const BasicTensor<T>&);
MF_LINALG_INSTANTIATE(float)
MF_LINALG_INSTANTIATE(double)
#undef MF_LINALG_INSTANTIATE

}  // namespace mf

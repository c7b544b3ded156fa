// conv1d and upsample_nearest_x2: argument checks, the forward kernel call and the backward
// closure, side by side. Kernels (and the measured choice of method) are in core/kernels/conv1d.h.
#include "core/ops/conv.h"

#include <algorithm>
#include <string>

#include "core/autograd.h"
#include "core/kernels/conv1d.h"

namespace mf {

namespace {

std::string conv_args(int64_t stride, int64_t padding, int64_t dilation) {
  return "stride " + std::to_string(stride) + ", padding " + std::to_string(padding) + ", dilation " +
         std::to_string(dilation);
}

// Checks conv1d's arguments and returns its geometry; throws ShapeError naming conv1d.
template <class T>
Conv1dGeometry conv1d_geometry(const BasicTensor<T>& x, const BasicTensor<T>& w, const BasicTensor<T>& bias,
                               int64_t stride, int64_t padding, int64_t dilation) {
  if (!x.defined() || !w.defined()) throw ShapeError("conv1d: x and weight must be defined tensors");
  if (x.ndim() != 3)
    throw_shape_error("conv1d", "x must be [N, C_in, T] (3-D) and weight [C_out, C_in, K]", x.shape(), w.shape());
  if (w.ndim() != 3)
    throw_shape_error("conv1d", "weight must be [C_out, C_in, K] (3-D); x is [N, C_in, T]", x.shape(), w.shape());
  if (x.size(1) != w.size(1))
    throw_shape_error("conv1d", "input channels differ: x [N, C_in, T] vs weight [C_out, C_in, K]", x.shape(),
                      w.shape());
  if (w.size(0) < 1 || w.size(1) < 1 || w.size(2) < 1)
    throw_shape_error("conv1d", "weight [C_out, C_in, K] needs C_out, C_in, K >= 1", x.shape(), w.shape());
  if (bias.defined() && (bias.ndim() != 1 || bias.size(0) != w.size(0)))
    throw_shape_error("conv1d", "bias must be [C_out] for weight [C_out, C_in, K]", bias.shape(), w.shape());
  if (stride < 1 || padding < 0 || dilation < 1)
    throw ShapeError("conv1d: expected stride >= 1, padding >= 0, dilation >= 1 (got " +
                     conv_args(stride, padding, dilation) + ")");
  Conv1dGeometry g;
  g.batch = x.size(0);
  g.in_channels = x.size(1);
  g.in_length = x.size(2);
  g.out_channels = w.size(0);
  g.kernel_size = w.size(2);
  g.stride = stride;
  g.padding = padding;
  g.dilation = dilation;
  if (x.size(2) + 2 * padding - dilation * (g.kernel_size - 1) - 1 < 0)
    throw_shape_error("conv1d",
                      "output length floor((T + 2p - d(K-1) - 1)/s) + 1 would be < 1 with " +
                          conv_args(stride, padding, dilation),
                      x.shape(), w.shape());
  return g;
}

}  // namespace

template <class T>
BasicTensor<T> conv1d(const BasicTensor<T>& x_in, const BasicTensor<T>& w_in, const BasicTensor<T>& bias_in,
                      int64_t stride, int64_t padding, int64_t dilation) {
  const Conv1dGeometry g = conv1d_geometry(x_in, w_in, bias_in, stride, padding, dilation);
  const BasicTensor<T> x = x_in.contiguous();  // [N, C_in, T]
  const BasicTensor<T> w = w_in.contiguous();  // [C_out, C_in, K]
  const BasicTensor<T> bias = bias_in.defined() ? bias_in.contiguous() : bias_in;  // [C_out] or undefined
  const int64_t To = g.out_length();
  BasicTensor<T> y = BasicTensor<T>::empty({g.batch, g.out_channels, To});  // [N, C_out, T_out]
  {
    BasicTensor<T> workspace = BasicTensor<T>::empty({std::max<int64_t>(conv1d_workspace_size(g), 1)});
    conv1d_forward(y.data(), x.data(), w.data(), bias.defined() ? bias.data() : nullptr, g, workspace.data());
  }
  if (needs_grad(x, w, bias)) {
    // Saves x and w (not the im2col buffer: backward rebuilds it chunk by chunk).
    attach_grad_fn(y, "conv1d", {x, w, bias}, [x, w, bias, g](const BasicTensor<T>& dy) {
      T* dx = grad_buffer(x);        // [N, C_in, T] or null
      T* dw = grad_buffer(w);        // [C_out, C_in, K] or null
      T* dbias = grad_buffer(bias);  // [C_out] or null
      if (!dx && !dw && !dbias) return;
      BasicTensor<T> workspace;
      if (dx || dw) workspace = BasicTensor<T>::empty({std::max<int64_t>(conv1d_workspace_size(g), 1)});
      if (dx) conv1d_backward_input(dx, dy.data(), w.data(), g, workspace.data());
      if (dw || dbias) conv1d_backward_weight(dw, dbias, dy.data(), x.data(), g, dw ? workspace.data() : nullptr);
    });
  }
  return y;
}

template <class T>
BasicTensor<T> upsample_nearest_x2(const BasicTensor<T>& x_in) {
  if (!x_in.defined()) throw ShapeError("upsample_nearest_x2: x must be a defined tensor");
  if (x_in.ndim() != 3) throw_shape_error("upsample_nearest_x2", "x must be [N, C, T] (3-D)", x_in.shape());
  const BasicTensor<T> x = x_in.contiguous();  // [N, C, T]
  const int64_t rows = x.size(0) * x.size(1), length = x.size(2);
  BasicTensor<T> y = BasicTensor<T>::empty({x.size(0), x.size(1), 2 * length});  // [N, C, 2T]
  upsample_nearest_x2_forward(y.data(), x.data(), rows, length);
  if (needs_grad(x)) {
    // Saves only x's handle (for its gradient buffer), no values are needed.
    attach_grad_fn(y, "upsample_nearest_x2", {x}, [x, rows, length](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) upsample_nearest_x2_backward(dx, dy.data(), rows, length);
    });
  }
  return y;
}

template BasicTensor<float> conv1d<float>(const BasicTensor<float>&, const BasicTensor<float>&,
                                          const BasicTensor<float>&, int64_t, int64_t, int64_t);
template BasicTensor<double> conv1d<double>(const BasicTensor<double>&, const BasicTensor<double>&,
                                            const BasicTensor<double>&, int64_t, int64_t, int64_t);
template BasicTensor<float> upsample_nearest_x2<float>(const BasicTensor<float>&);
template BasicTensor<double> upsample_nearest_x2<double>(const BasicTensor<double>&);

}  // namespace mf

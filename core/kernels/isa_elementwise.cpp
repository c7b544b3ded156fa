// SIMD bodies of the elementwise, activation and sum kernels. Compiled three times
// (cmake/MultiIsa.cmake) into mf::isa_scalar / isa_avx2 / isa_avx512; each copy exports one
// ElementwiseIsaKernels table and elementwise_dispatch.cpp picks a table at run time and splits
// the work over threads. Float only, single-threaded, no allocation.
//
// Every loop finishes its last partial vector by running the same vector code on a zero-padded
// copy, so an element's result never depends on where a range starts or ends: splitting a loop
// across threads cannot change a bit. Transcendentals use only core/kernels/simd.h helpers.
//
// Accuracy of the float kernels against double-precision <cmath>, measured on grids of 2e6 points,
// the same at every ISA level (tests/core/test_elementwise.cpp, "kernels: erf and activation
// accuracy", checks the bounds in brackets):
//   erf            1.3e-7 absolute (2.3 ulp)                          [1.5e-7 absolute]
//   exp            1.3 ulp on [-87, 88]                               [2.5e-7 relative]
//   tanh           1.4 ulp                                            [2.5e-7 relative]
//   sigmoid, silu  3.0 ulp on [-30, 30]                               [3.6e-7 relative]
//   gelu           7.2 ulp (5.1e-7 relative) on [-13, 13], including   [6e-7 relative]
//                  the far negative tail where 1 + erf(x/sqrt2) would cancel
// Below x = -13 gelu returns x Phi(-13) (< 1e-37 in magnitude) instead of the even smaller truth.
// NaN inputs propagate to NaN outputs.
#include <cmath>
#include <cstdint>
#include <cstring>

// GCC 12's avx512fintrin.h initialises its "undefined" vectors as `__m512 __Y = __Y;`, which
// -Wuninitialized reports at every inlined _mm512_max_ps / extract (GCC bug 105593, fixed in 13).
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ < 13
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include "core/kernels/elementwise.h"
#include "core/kernels/simd.h"

namespace mf::MF_ISA_NS {
namespace {

constexpr int W = kVecWidth;

// ---------------------------------------------------------------------------------------------
// Lane helpers built from simd.h.

// m ? a : b for a mask m from vgt_mask (every lane exactly 0 or 1). Both a and b must be finite
// (0 * inf is NaN), so callers clamp inputs until both branches are finite.
inline vf vselect01(vf m, vf a, vf b) { return vadd(vmul(m, a), vmul(vsub(vset1(1.0f), m), b)); }

// +1 where x > 0, -1 elsewhere.
inline vf vsign_pos(vf x) { return vsub(vmul(vset1(2.0f), vgt_mask(x, vzero())), vset1(1.0f)); }

// min(max(x, lo), hi) with a NaN in x passed through: simd.h's vmax/vmin return their second
// operand when a lane is NaN (like maxps), so x goes second.
inline vf vclamp(vf x, float lo, float hi) { return vmin(vset1(hi), vmax(vset1(lo), x)); }

// Horner: c[0] t^(N-1) + c[1] t^(N-2) + ... + c[N-1].
template <int N>
inline vf vpoly(vf t, const float (&c)[N]) {
  vf p = vset1(c[0]);
  for (int i = 1; i < N; ++i) p = vfmadd(p, t, vset1(c[i]));
  return p;
}

// exp(-s x^2) for s in {1/2, 1} and |x| <= 13, to a few ulp. Rounding x^2 would cost up to
// 2^-24 * x^2 of relative error (6e-6 at x = 10), so x^2 is split as hi^2 + (x - hi)(x + hi)
// with hi = x rounded to a multiple of 1/16: hi^2 is exact in float, and (x - hi) is exact.
inline vf vexp_neg_square(vf x, float s) {
  const vf hi = vmul(vround_nearest(vmul(x, vset1(16.0f))), vset1(0.0625f));
  const vf lo = vmul(vsub(x, hi), vadd(x, hi));
  return vmul(vexp(vmul(vset1(-s), vmul(hi, hi))), vexp(vmul(vset1(-s), lo)));
}

// erf(a)/a = P(a^2) on [0, 1]; degree 6 in a^2, least squares on Chebyshev nodes, refitted term by
// term after rounding each coefficient to float. Max relative error 5.4e-8 (exact arithmetic).
constexpr float kErfCenter[7] = {-2.551904981e-05f, -4.855043662e-04f, 4.828662146e-03f,
                                 -2.666415833e-02f, 1.127903983e-01f,  -3.761222363e-01f,
                                 1.128379107e+00f};
// erfcx(a) = exp(a^2) erfc(a) = Q(t), t = 1 / (1 + a/2), on a in [0.5, 9.5]; degree 9 in t, fitted
// as above. Max relative error 1.6e-9 (exact arithmetic).
constexpr float kErfcxTail[10] = {-7.559622824e-02f, 3.562784493e-01f, -6.202583909e-01f,
                                  4.161280394e-01f,  -1.145307571e-01f, 2.381573766e-01f,
                                  2.340680808e-01f,  2.837720513e-01f,  2.819677889e-01f,
                                  4.213524790e-06f};
// tanh(x)/x = P(x^2) on [0, 0.625]; degree 5, fitted as above. Max relative error 4.6e-9.
constexpr float kTanhCenter[6] = {-5.698543508e-03f, 2.063280530e-02f, -5.373758450e-02f,
                                  1.333141327e-01f,  -3.333328068e-01f, 1.000000000e+00f};

constexpr float kInvSqrt2 = 0.70710678118654752f;
constexpr float kInvSqrt2Pi = 0.39894228040143268f;

// erf(x): |x| < 1: x P(x^2); else sign(x) (1 - exp(-x^2) Q(1 / (1 + |x|/2))). |x| is clamped to 4,
// where erf rounds to +-1.
inline vf verf(vf x_in) {
  const vf x = vclamp(x_in, -4.0f, 4.0f);
  const vf a = vabs(x);
  const vf center = vmul(x, vpoly(vmul(x, x), kErfCenter));
  const vf t = vdiv(vset1(1.0f), vfmadd(vset1(0.5f), a, vset1(1.0f)));
  const vf erfc_a = vmul(vexp_neg_square(a, 1.0f), vpoly(t, kErfcxTail));
  const vf tail = vmul(vsign_pos(x), vsub(vset1(1.0f), erfc_a));
  return vselect01(vgt_mask(vset1(1.0f), a), center, tail);
}

// The standard normal's cdf Phi(x) = erfc(-x/sqrt2)/2 and pdf phi(x) = exp(-x^2/2)/sqrt(2 pi), for
// x clamped to [-13, 13]. |x| < 1/sqrt2 uses 1/2 + (z/2) P(z^2), z = x/sqrt2; beyond, the tail
// erfc(|z|) = exp(-x^2/2) Q(t) keeps full relative accuracy where 1 + erf(z) would cancel.
// Returns the clamped x (the factor for x phi(x)).
inline vf vnormal_cdf_pdf(vf x_in, vf& cdf, vf& pdf) {
  const vf x = vclamp(x_in, -13.0f, 13.0f);
  const vf z = vmul(x, vset1(kInvSqrt2));
  const vf a = vabs(z);
  const vf center = vfmadd(vmul(vset1(0.5f), z), vpoly(vmul(z, z), kErfCenter), vset1(0.5f));
  const vf e = vexp_neg_square(x, 0.5f);
  const vf t = vdiv(vset1(1.0f), vfmadd(vset1(0.5f), a, vset1(1.0f)));
  const vf half_erfc = vmul(vmul(vset1(0.5f), e), vpoly(t, kErfcxTail));
  const vf tail = vselect01(vgt_mask(x, vzero()), vsub(vset1(1.0f), half_erfc), half_erfc);
  cdf = vselect01(vgt_mask(vset1(0.5f), a), center, tail);
  pdf = vmul(e, vset1(kInvSqrt2Pi));
  return x;
}

// tanh(x): |x| < 0.625: x P(x^2); else sign(x) (1 - 2 / (exp(2|x|) + 1)). |x| is clamped to 10
// (tanh rounds to +-1 from |x| = 9.01 on).
inline vf vtanh(vf x_in) {
  const vf x = vclamp(x_in, -10.0f, 10.0f);
  const vf a = vabs(x);
  const vf center = vmul(x, vpoly(vmul(x, x), kTanhCenter));
  const vf e = vexp(vadd(a, a));
  const vf tail = vmul(vsign_pos(x), vsub(vset1(1.0f), vdiv(vset1(2.0f), vadd(e, vset1(1.0f)))));
  return vselect01(vgt_mask(vset1(0.625f), a), center, tail);
}

// 0 where x is NaN, 1 elsewhere (x > -inf or x < +inf holds for every non-NaN x).
inline vf vnot_nan(vf x) {
  const vf above = vgt_mask(x, vset1(-INFINITY));
  const vf below = vgt_mask(vset1(INFINITY), x);
  return vsub(vadd(above, below), vmul(above, below));
}
// r where m == 1, NaN where m == 0 (0/0): re-injects the NaNs that vexp's clamp removes.
inline vf vkeep_nan(vf r, vf not_nan) { return vadd(r, vdiv(vzero(), not_nan)); }

// exp(x) with std::exp's edges: +inf above ln(FLT_MAX), 0 below -87.3 (where vexp clamps; the
// true values there are below 1.2e-38), NaN kept.
inline vf vexp_full(vf x) {
  const vf r = vexp(x);
  const vf overflow = vgt_mask(x, vset1(88.7228391f));
  const vf underflow = vgt_mask(vset1(-87.3f), x);
  return vkeep_nan(vmul(vdiv(r, vsub(vset1(1.0f), overflow)), vsub(vset1(1.0f), underflow)), vnot_nan(x));
}

// sigmoid(x) = 1 / (1 + exp(-x)) (0 once exp(-x) overflows, as in float PyTorch)
inline vf vsigmoid(vf x) { return vdiv(vset1(1.0f), vadd(vset1(1.0f), vexp_full(vsub(vzero(), x)))); }

// ---------------------------------------------------------------------------------------------
// Loop helpers: an input read contiguously (In<true>) or as one broadcast value (In<false>).

template <bool kContiguous>
struct In {
  const float* p;
  vf load(int64_t i) const {
    if constexpr (kContiguous) return vload(p + i);
    else return vset1(*p);
  }
  // The last `rest` (< W) elements, zero-padded to a full vector.
  vf load_tail(int64_t i, int64_t rest) const {
    if constexpr (kContiguous) {
      float buf[W] = {};
      std::memcpy(buf, p + i, sizeof(float) * static_cast<size_t>(rest));
      return vload(buf);
    } else {
      return vset1(*p);
    }
  }
};
using Contig = In<true>;

// out[i] = f(in_0[i], in_1[i], ...) for i < n; out may be one of the inputs.
template <class F, class... Ins>
inline void map_n(float* out, int64_t n, F f, Ins... ins) {
  int64_t i = 0;
  for (; i + W <= n; i += W) vstore(out + i, f(ins.load(i)...));
  if (i < n) {
    float buf[W];
    vstore(buf, f(ins.load_tail(i, n - i)...));
    std::memcpy(out + i, buf, sizeof(float) * static_cast<size_t>(n - i));
  }
}

// ---------------------------------------------------------------------------------------------
// Binary ops. Steps are template flags so the inner loops carry no branches.

// out = a op b
template <bool kA, bool kB>
void binary_forward_steps(BinaryOp op, float* out, const float* a, const float* b, int64_t n) {
  const In<kA> A{a};
  const In<kB> B{b};
  switch (op) {
    case BinaryOp::Add: map_n(out, n, [](vf x, vf y) { return vadd(x, y); }, A, B); return;
    case BinaryOp::Sub: map_n(out, n, [](vf x, vf y) { return vsub(x, y); }, A, B); return;
    case BinaryOp::Mul: map_n(out, n, [](vf x, vf y) { return vmul(x, y); }, A, B); return;
    case BinaryOp::Div: map_n(out, n, [](vf x, vf y) { return vdiv(x, y); }, A, B); return;
  }
}
void binary_forward(BinaryOp op, float* out, const float* a, int64_t a_step, const float* b, int64_t b_step,
                    int64_t n) {
  if (a_step && b_step) binary_forward_steps<true, true>(op, out, a, b, n);
  else if (a_step) binary_forward_steps<true, false>(op, out, a, b, n);
  else if (b_step) binary_forward_steps<false, true>(op, out, a, b, n);
  else binary_forward_steps<false, false>(op, out, a, b, n);
}

// da += dout * d(a op b)/da: add, sub: dout; mul: dout * b; div: dout / b
template <bool kB>
void binary_backward_a_steps(BinaryOp op, float* da, const float* dout, const float* b, int64_t n) {
  const Contig D{da}, G{dout};
  const In<kB> B{b};
  switch (op) {
    case BinaryOp::Add:
    case BinaryOp::Sub: map_n(da, n, [](vf d, vf g) { return vadd(d, g); }, D, G); return;
    case BinaryOp::Mul: map_n(da, n, [](vf d, vf g, vf y) { return vfmadd(g, y, d); }, D, G, B); return;
    case BinaryOp::Div: map_n(da, n, [](vf d, vf g, vf y) { return vadd(d, vdiv(g, y)); }, D, G, B); return;
  }
}
void binary_backward_a(BinaryOp op, float* da, const float* dout, const float* b, int64_t b_step, int64_t n) {
  if (b_step) binary_backward_a_steps<true>(op, da, dout, b, n);
  else binary_backward_a_steps<false>(op, da, dout, b, n);
}

// db += dout * d(a op b)/db: add: dout; sub: -dout; mul: dout * a; div: -dout * a / b^2
template <bool kA, bool kB>
void binary_backward_b_steps(BinaryOp op, float* db, const float* dout, const float* a, const float* b,
                             int64_t n) {
  const Contig D{db}, G{dout};
  const In<kA> A{a};
  const In<kB> B{b};
  switch (op) {
    case BinaryOp::Add: map_n(db, n, [](vf d, vf g) { return vadd(d, g); }, D, G); return;
    case BinaryOp::Sub: map_n(db, n, [](vf d, vf g) { return vsub(d, g); }, D, G); return;
    case BinaryOp::Mul: map_n(db, n, [](vf d, vf g, vf x) { return vfmadd(g, x, d); }, D, G, A); return;
    case BinaryOp::Div:
      map_n(db, n, [](vf d, vf g, vf x, vf y) { return vsub(d, vdiv(vmul(g, x), vmul(y, y))); }, D, G, A, B);
      return;
  }
}
void binary_backward_b(BinaryOp op, float* db, const float* dout, const float* a, int64_t a_step, const float* b,
                       int64_t b_step, int64_t n) {
  if (a_step && b_step) binary_backward_b_steps<true, true>(op, db, dout, a, b, n);
  else if (a_step) binary_backward_b_steps<true, false>(op, db, dout, a, b, n);
  else if (b_step) binary_backward_b_steps<false, true>(op, db, dout, a, b, n);
  else binary_backward_b_steps<false, false>(op, db, dout, a, b, n);
}

// ---------------------------------------------------------------------------------------------
// Activations. Backward kernels: dx += dy * f'(saved).

// y = max(x, 0)
void relu_forward(float* y, const float* x, int64_t n) {
  map_n(y, n, [](vf v) { return vmax(vzero(), v); }, Contig{x});
}
// dx += dy * [x > 0]
void relu_backward(float* dx, const float* dy, const float* x, int64_t n) {
  map_n(dx, n, [](vf d, vf g, vf v) { return vfmadd(g, vgt_mask(v, vzero()), d); }, Contig{dx}, Contig{dy},
        Contig{x});
}

// y = x Phi(x)
void gelu_forward(float* y, const float* x, int64_t n) {
  map_n(y, n,
        [](vf v) {
          vf cdf, pdf;
          vnormal_cdf_pdf(v, cdf, pdf);
          return vmul(v, cdf);
        },
        Contig{x});
}
// dx += dy * (Phi(x) + x phi(x))
void gelu_backward(float* dx, const float* dy, const float* x, int64_t n) {
  map_n(dx, n,
        [](vf d, vf g, vf v) {
          vf cdf, pdf;
          const vf xc = vnormal_cdf_pdf(v, cdf, pdf);
          return vfmadd(g, vfmadd(xc, pdf, cdf), d);
        },
        Contig{dx}, Contig{dy}, Contig{x});
}

// y = x / (1 + exp(-x))  (one division instead of x * sigmoid(x))
void silu_forward(float* y, const float* x, int64_t n) {
  map_n(y, n, [](vf v) { return vdiv(v, vadd(vset1(1.0f), vexp_full(vsub(vzero(), v)))); }, Contig{x});
}
// dx += dy * s (1 + x (1 - s)), s = sigmoid(x) = 1 / (1 + e), e = exp(-x). 1 - s is taken as e s:
// from a rounded s it would lose x * 6e-8 absolute for large x. x is clamped to [-88, 88], where
// the factor is already 0 or 1.
void silu_backward(float* dx, const float* dy, const float* x, int64_t n) {
  map_n(dx, n,
        [](vf d, vf g, vf v) {
          const vf one = vset1(1.0f);
          const vf xc = vclamp(v, -88.0f, 88.0f);
          const vf e = vexp(vsub(vzero(), xc));
          const vf s = vdiv(one, vadd(one, e));
          return vfmadd(g, vmul(s, vfmadd(xc, vmul(e, s), one)), d);
        },
        Contig{dx}, Contig{dy}, Contig{x});
}

// y = tanh(x)
void tanh_forward(float* y, const float* x, int64_t n) { map_n(y, n, [](vf v) { return vtanh(v); }, Contig{x}); }
// dx += dy * (1 - y^2)
void tanh_backward(float* dx, const float* dy, const float* y, int64_t n) {
  map_n(dx, n, [](vf d, vf g, vf t) { return vfmadd(g, vfnmadd(t, t, vset1(1.0f)), d); }, Contig{dx}, Contig{dy},
        Contig{y});
}

// y = 1 / (1 + exp(-x))
void sigmoid_forward(float* y, const float* x, int64_t n) {
  map_n(y, n, [](vf v) { return vsigmoid(v); }, Contig{x});
}
// dx += dy * y (1 - y)
void sigmoid_backward(float* dx, const float* dy, const float* y, int64_t n) {
  map_n(dx, n, [](vf d, vf g, vf s) { return vfmadd(g, vmul(s, vsub(vset1(1.0f), s)), d); }, Contig{dx},
        Contig{dy}, Contig{y});
}

// y = exp(x)
void exp_forward(float* y, const float* x, int64_t n) { map_n(y, n, [](vf v) { return vexp_full(v); }, Contig{x}); }

// y = erf(x)
void erf_forward(float* y, const float* x, int64_t n) { map_n(y, n, [](vf v) { return verf(v); }, Contig{x}); }

// ---------------------------------------------------------------------------------------------
// Sums.

// sum x[n]: four vector accumulators over 4W-element steps, the remaining full vectors into the
// first, then (acc0 + acc1) + (acc2 + acc3), the lanes by vreduce_add's fixed tree, and the last
// n mod W elements left to right.
float sum(const float* x, int64_t n) {
  vf acc0 = vzero(), acc1 = vzero(), acc2 = vzero(), acc3 = vzero();
  int64_t i = 0;
  for (; i + 4 * W <= n; i += 4 * W) {
    acc0 = vadd(acc0, vload(x + i));
    acc1 = vadd(acc1, vload(x + i + W));
    acc2 = vadd(acc2, vload(x + i + 2 * W));
    acc3 = vadd(acc3, vload(x + i + 3 * W));
  }
  for (; i + W <= n; i += W) acc0 = vadd(acc0, vload(x + i));
  float s = vreduce_add(vadd(vadd(acc0, acc1), vadd(acc2, acc3)));
  for (; i < n; ++i) s += x[i];
  return s;
}

// out[c] = x[0, c] + x[1, c] + ... + x[rows-1, c]   (x rows ld apart)
void sum_columns(float* out, const float* x, int64_t rows, int64_t cols, int64_t ld) {
  if (rows == 0) {
    std::memset(out, 0, sizeof(float) * static_cast<size_t>(cols));
    return;
  }
  std::memcpy(out, x, sizeof(float) * static_cast<size_t>(cols));
  for (int64_t r = 1; r < rows; ++r) map_n(out, cols, [](vf s, vf v) { return vadd(s, v); }, Contig{out}, Contig{x + r * ld});
}

}  // namespace

const ElementwiseIsaKernels kElementwiseKernels = {
    binary_forward,  binary_backward_a, binary_backward_b, relu_forward,    relu_backward,
    gelu_forward,    gelu_backward,     silu_forward,      silu_backward,   tanh_forward,
    tanh_backward,   sigmoid_forward,   sigmoid_backward,  exp_forward,     erf_forward,
    sum,             sum_columns,
};

}  // namespace mf::MF_ISA_NS

// The bf16 GEMM (Precision::Bf16, core/kernels/bf16_gemm.cpp) and the layer precision
// (core/precision.h). Cases that need AVX512_BF16 skip with a message on a CPU without it.
//
// Tolerances, for inputs in [-1, 1] and S = |alpha| sum_k |a_k b_k| + |beta c| + |bias| per element
// (in double), u = 2^-24 (fp32 unit roundoff):
//   bf16 kernel vs its scalar reference gemm_bf16_reference: the same operands (both round with
//     round-to-nearest-even, bf16 products are exact in fp32), only the summation order differs
//     (k pairs inside vdpbf16ps, K blocks added into C, alpha applied per block), so
//     |c - ref| <= 2 (K + 4) u S  (two recursive-sum error bounds, plus the epilogue roundings);
//   bf16 kernel vs the exact product of the unrounded fp32 operands (in double): bf16 keeps 8
//     significant bits, so each rounded operand is off by at most 2^-8 relative (its unit
//     roundoff), a product by 2^-7 + 2^-16, so |c - exact| <= (2^-7 + 2^-16 + 2 (K + 4) u) S.
// One wrong or missing term is off by ~|a_k b_k| ~ 0.25, far outside both for the sizes here.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "core/kernels/conv1d.h"
#include "core/kernels/gemm.h"
#include "core/kernels/isa.h"
#include "core/ops/conv.h"
#include "core/ops/linalg.h"
#include "core/parallel.h"
#include "core/precision.h"
#include "core/tensor.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

constexpr double kU = 1.0 / 16777216.0;  // 2^-24
constexpr double kBf16ProductRel = 1.0 / 128.0 + 1.0 / 65536.0;  // 2^-7 + 2^-16

float bits_to_float(uint32_t u) {
  float f;
  std::memcpy(&f, &u, sizeof(f));
  return f;
}
uint32_t float_to_bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof(u));
  return u;
}

struct Problem {
  bool ta = false, tb = false;
  int64_t M = 1, N = 1, K = 1;
  int64_t pad = 0;  // added to every leading dimension
  float alpha = 1.0f, beta = 0.0f;
  Epilogue epilogue = Epilogue::None;
  int64_t lda() const { return (ta ? M : K) + pad; }
  int64_t ldb() const { return (tb ? K : N) + pad; }
  int64_t ldc() const { return N + pad; }
  std::string str() const {
    return "M=" + std::to_string(M) + " N=" + std::to_string(N) + " K=" + std::to_string(K) + " ta=" +
           std::to_string(ta) + " tb=" + std::to_string(tb) + " pad=" + std::to_string(pad) + " alpha=" +
           std::to_string(alpha) + " beta=" + std::to_string(beta) + " epilogue=" +
           std::to_string(static_cast<int>(epilogue));
  }
};

struct Operands {
  std::vector<float> A, B, C0, bias;
};

Operands make_operands(const Problem& p, uint64_t seed) {
  Operands o;
  o.A = test::uniform_floats((p.ta ? p.K : p.M) * p.lda(), seed * 4 + 1);
  o.B = test::uniform_floats((p.tb ? p.N : p.K) * p.ldb(), seed * 4 + 2);
  o.C0 = test::uniform_floats(p.M * p.ldc(), seed * 4 + 3);
  o.bias = test::uniform_floats(p.N, seed * 4 + 4);
  if (p.beta == 0.0f)
    for (float& c : o.C0) c = std::numeric_limits<float>::quiet_NaN();  // must not be read
  return o;
}

std::vector<float> run(const Problem& p, const Operands& o, Precision prec) {
  std::vector<float> C = o.C0;
  gemm_ex(p.ta, p.tb, p.M, p.N, p.K, p.alpha, o.A.data(), p.lda(), o.B.data(), p.ldb(), p.beta, C.data(), p.ldc(),
          p.epilogue, p.epilogue == Epilogue::None ? nullptr : o.bias.data(), prec);
  return C;
}

double op_a(const Problem& p, const Operands& o, int64_t i, int64_t k) {
  return p.ta ? o.A[k * p.lda() + i] : o.A[i * p.lda() + k];
}
double op_b(const Problem& p, const Operands& o, int64_t k, int64_t j) {
  return p.tb ? o.B[j * p.ldb() + k] : o.B[k * p.ldb() + j];
}

// S[i, j] of the header comment, in double.
std::vector<double> magnitude(const Problem& p, const Operands& o) {
  std::vector<double> S(static_cast<size_t>(p.M * p.N));
  for (int64_t i = 0; i < p.M; ++i)
    for (int64_t j = 0; j < p.N; ++j) {
      double s = 0;
      for (int64_t k = 0; k < p.K; ++k) s += std::fabs(op_a(p, o, i, k) * op_b(p, o, k, j));
      s *= std::fabs(p.alpha);
      if (p.beta != 0.0f) s += std::fabs(p.beta * o.C0[i * p.ldc() + j]);
      if (p.epilogue != Epilogue::None) s += std::fabs(o.bias[j]);
      S[i * p.N + j] = s;
    }
  return S;
}

// ref = epi(gemm_bf16_reference(...)) (float, rounded operands) or the exact product in double.
std::vector<double> reference(const Problem& p, const Operands& o, bool bf16_operands) {
  std::vector<double> ref(static_cast<size_t>(p.M * p.N));
  if (bf16_operands) {
    std::vector<float> C = o.C0;
    gemm_bf16_reference(p.ta, p.tb, p.M, p.N, p.K, p.alpha, o.A.data(), p.lda(), o.B.data(), p.ldb(), p.beta,
                        C.data(), p.ldc());
    for (int64_t i = 0; i < p.M; ++i)
      for (int64_t j = 0; j < p.N; ++j) ref[i * p.N + j] = C[i * p.ldc() + j];
  } else {
    for (int64_t i = 0; i < p.M; ++i)
      for (int64_t j = 0; j < p.N; ++j) {
        double s = 0;
        for (int64_t k = 0; k < p.K; ++k) s += op_a(p, o, i, k) * op_b(p, o, k, j);
        ref[i * p.N + j] = p.alpha * s + (p.beta == 0.0f ? 0.0 : p.beta * double(o.C0[i * p.ldc() + j]));
      }
  }
  if (p.epilogue != Epilogue::None)
    for (int64_t i = 0; i < p.M; ++i)
      for (int64_t j = 0; j < p.N; ++j) {
        double& r = ref[i * p.N + j];
        r += o.bias[j];
        if (p.epilogue == Epilogue::BiasRelu && r < 0) r = 0;
      }
  return ref;
}

// |C - ref| <= rel * S elementwise (S = magnitude(p, o)); padding columns of C untouched.
// Returns max |C-ref|/S.
double check_bound(const Problem& p, const Operands& o, const std::vector<float>& C, const std::vector<double>& ref,
                   double rel, const std::vector<double>& S) {
  double worst_ratio = 0;
  int64_t bad = 0, first_bad = -1;
  bool padding_intact = true;
  for (int64_t i = 0; i < p.M; ++i)
    for (int64_t j = 0; j < p.ldc(); ++j) {
      const float c = C[i * p.ldc() + j];
      if (j >= p.N) {
        if (float_to_bits(c) != float_to_bits(o.C0[i * p.ldc() + j])) padding_intact = false;
        continue;
      }
      const double d = std::fabs(double(c) - ref[i * p.N + j]), s = S[i * p.N + j];
      if (!(d <= rel * s + 1e-30)) {
        if (first_bad < 0) first_bad = i * p.N + j;
        ++bad;
      }
      if (s > 0) worst_ratio = std::max(worst_ratio, d / s);
    }
  INFO(p.str() << ": " << bad << " elements outside " << rel << " * S, first at " << first_bad
               << ", worst |diff|/S " << worst_ratio);
  CHECK(bad == 0);
  CHECK(padding_intact);
  return worst_ratio;
}

bool need_bf16() {
  if (bf16_gemm_available()) return true;
  MESSAGE("skipped: this CPU (or the active kernel set " << std::string(isa_name(active_isa())) << ") has no AVX512_BF16");
  return false;
}

}  // namespace

TEST_CASE("bf16: scalar reference conversion rounds to nearest even, flushes denormals, keeps NaN and Inf") {
  CHECK(bf16_from_float(1.0f) == 0x3F80);
  CHECK(bf16_from_float(-2.0f) == 0xC000);
  CHECK(bf16_from_float(0.0f) == 0x0000);
  CHECK(bf16_from_float(-0.0f) == 0x8000);
  // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties to even (1.0); 1 + 3*2^-8 ties up to 1 + 2^-6.
  CHECK(bf16_from_float(bits_to_float(0x3F808000u)) == 0x3F80);
  CHECK(bf16_from_float(bits_to_float(0x3F818000u)) == 0x3F82);
  CHECK(bf16_from_float(bits_to_float(0x3F808001u)) == 0x3F81);  // just above halfway rounds up
  CHECK(bf16_from_float(bits_to_float(0x3F807FFFu)) == 0x3F80);  // just below rounds down
  CHECK(bf16_from_float(bits_to_float(0x00000001u)) == 0x0000);  // denormal -> +0
  CHECK(bf16_from_float(bits_to_float(0x807FFFFFu)) == 0x8000);  // denormal -> -0
  CHECK(bf16_from_float(std::numeric_limits<float>::infinity()) == 0x7F80);
  CHECK(bf16_from_float(-std::numeric_limits<float>::infinity()) == 0xFF80);
  CHECK(bf16_from_float(std::numeric_limits<float>::max()) == 0x7F80);  // rounds up to Inf
  const uint16_t nan = bf16_from_float(std::numeric_limits<float>::quiet_NaN());
  CHECK((nan & 0x7F80) == 0x7F80);
  CHECK((nan & 0x007F) != 0);
  CHECK((bf16_from_float(bits_to_float(0x7F800001u)) & 0x0040) != 0);  // a signalling NaN is quieted
  CHECK(float_from_bf16(0x3F80) == 1.0f);
  CHECK(float_from_bf16(0xC0A0) == -5.0f);
  // Round trip: every bf16 value (finite, normal) converts to itself.
  for (uint32_t b = 0; b < 0x10000; ++b) {
    const uint32_t e = b & 0x7F80;
    if (e == 0 || e == 0x7F80) continue;
    if (bf16_from_float(float_from_bf16(static_cast<uint16_t>(b))) != b) {
      FAIL("round trip of bf16 bits " << b);
      break;
    }
  }
}

TEST_CASE("bf16: the kernels' vector conversion equals the scalar reference bit for bit") {
  if (!need_bf16()) return;
  std::vector<float> x;
  for (uint32_t u : {0x3F808000u, 0x3F818000u, 0x3F808001u, 0x3F807FFFu, 0x00000001u, 0x807FFFFFu, 0x00800000u,
                     0x7F7FFFFFu, 0xFF7FFFFFu, 0x7F800000u, 0xFF800000u, 0x7FC00000u, 0xFFC00001u, 0x7F800001u,
                     0x00000000u, 0x80000000u, 0x3F7FFFFFu, 0x477FFF80u})
    x.push_back(bits_to_float(u));
  // Random bit patterns over all exponents, and random values in [-1, 1).
  uint64_t s = 12345;
  for (int i = 0; i < 20000; ++i) {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    x.push_back(bits_to_float(static_cast<uint32_t>(s >> 32)));
  }
  const std::vector<float> r = test::uniform_floats(1000, 7);
  x.insert(x.end(), r.begin(), r.end());
  for (int64_t n : test::kAwkwardSizes) {
    CAPTURE(n);
    std::vector<uint16_t> y(static_cast<size_t>(n) + 1, 0xABCD);
    REQUIRE(bf16_convert_vector(x.data(), n, y.data()));
    CHECK(y[static_cast<size_t>(n)] == 0xABCD);  // nothing past n written
  }
  std::vector<uint16_t> y(x.size());
  REQUIRE(bf16_convert_vector(x.data(), static_cast<int64_t>(x.size()), y.data()));
  int64_t mismatches = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const uint16_t want = bf16_from_float(x[i]);
    const bool both_nan = (want & 0x7F80) == 0x7F80 && (want & 0x7F) && (y[i] & 0x7F80) == 0x7F80 && (y[i] & 0x7F);
    if (y[i] != want && !(both_nan && (y[i] & 0x8000) == (want & 0x8000))) {
      if (mismatches++ < 5) MESSAGE("input bits " << float_to_bits(x[i]) << ": vector " << y[i] << ", scalar " << want);
    }
  }
  CHECK(mismatches == 0);
}

TEST_CASE("bf16 gemm: against its scalar reference on awkward shapes, all transposes, both epilogues") {
  if (!need_bf16()) return;
  const int64_t sizes[] = {1, 3, 17, 33, 255};
  uint64_t seed = 100;
  double worst = 0;
  for (int64_t M : sizes)
    for (int64_t N : sizes)
      for (int64_t K : {int64_t{1}, int64_t{2}, int64_t{7}, int64_t{16}, int64_t{255}})
        for (int t = 0; t < 4; ++t) {
          Problem p;
          p.M = M, p.N = N, p.K = K, p.ta = t & 1, p.tb = (t >> 1) & 1;
          p.pad = (t == 3) ? 3 : 0;
          p.epilogue = static_cast<Epilogue>(seed % 3);
          p.beta = (seed % 2) ? 0.0f : 0.75f;
          const Operands o = make_operands(p, seed++);
          worst = std::max(worst, check_bound(p, o, run(p, o, Precision::Bf16), reference(p, o, true),
                                              2.0 * double(K + 4) * kU, magnitude(p, o)));
        }
  MESSAGE("worst |bf16 kernel - scalar reference| / S = " << worst);
}

TEST_CASE("bf16 gemm: shapes crossing the register tile and cache blocks (K > 512, odd K blocks, M > 224)") {
  if (!need_bf16()) return;
  // (kept small: the double references are O(MNK) each and the suite runs under the sanitizers)
  const int64_t shapes[][3] = {{14, 32, 513}, {15, 33, 1025}, {229, 33, 1000}, {450, 97, 31}, {13, 4100, 9},
                               {230, 40, 1537}};
  uint64_t seed = 900;
  for (const auto& sh : shapes)
    for (int t = 0; t < 4; ++t) {
      Problem p;
      p.M = sh[0], p.N = sh[1], p.K = sh[2], p.ta = t & 1, p.tb = (t >> 1) & 1;
      p.alpha = t == 1 ? -0.5f : 1.0f;
      p.beta = t == 2 ? 1.0f : 0.0f;
      p.epilogue = t == 3 ? Epilogue::BiasRelu : Epilogue::None;
      const Operands o = make_operands(p, seed++);
      const std::vector<float> C = run(p, o, Precision::Bf16);
      const std::vector<double> S = magnitude(p, o);
      check_bound(p, o, C, reference(p, o, true), 2.0 * double(p.K + 4) * kU, S);
      check_bound(p, o, C, reference(p, o, false), kBf16ProductRel + 2.0 * double(p.K + 4) * kU, S);
    }
}

TEST_CASE("bf16 gemm: against the exact product within bf16 rounding (2^-8 per operand)") {
  if (!need_bf16()) return;
  uint64_t seed = 300;
  double worst_bf16 = 0, worst_fp32 = 0;
  for (int64_t n : {7, 64, 200})
    for (int t = 0; t < 4; ++t) {
      Problem p;
      p.M = n, p.N = n + 5, p.K = 2 * n + 1, p.ta = t & 1, p.tb = (t >> 1) & 1;
      const Operands o = make_operands(p, seed++);
      const std::vector<double> exact = reference(p, o, false), S = magnitude(p, o);
      const double rel = kBf16ProductRel + 2.0 * double(p.K + 4) * kU;
      worst_bf16 = std::max(worst_bf16, check_bound(p, o, run(p, o, Precision::Bf16), exact, rel, S));
      worst_fp32 = std::max(worst_fp32, check_bound(p, o, run(p, o, Precision::Fp32), exact, rel, S));
    }
  MESSAGE("worst |C - exact| / S: bf16 " << worst_bf16 << ", fp32 " << worst_fp32 << " (bound 2^-7 + 2^-16 = 0.0078)");
  CHECK(worst_bf16 > worst_fp32);  // the bf16 path really rounds its operands
}

TEST_CASE("bf16 gemm: bit-identical results with 1 and 2 threads") {
  if (!need_bf16()) return;
  test::ThreadRestore thread_restore;
  uint64_t seed = 4000;
  const int64_t shapes[][3] = {{200, 150, 600}, {20, 2000, 100}, {513, 255, 17}, {100, 100, 100}, {700, 64, 1100}};
  for (const auto& s : shapes)
    for (int t = 0; t < 4; ++t) {
      Problem p;
      p.M = s[0], p.N = s[1], p.K = s[2], p.ta = t & 1, p.tb = (t >> 1) & 1;
      p.beta = t == 2 ? 0.5f : 0.0f;
      p.epilogue = t == 1 ? Epilogue::BiasRelu : Epilogue::None;
      p.pad = 5;
      INFO(p.str());
      const Operands o = make_operands(p, seed++);
      set_num_threads(1);
      const std::vector<float> one = run(p, o, Precision::Bf16);
      set_num_threads(2);
      const std::vector<float> two = run(p, o, Precision::Bf16);
      CHECK(std::memcmp(one.data(), two.data(), one.size() * sizeof(float)) == 0);
    }
}

TEST_CASE("bf16 gemm: without AVX512_BF16 (a lower kernel set) a bf16 call is the fp32 call") {
  test::IsaRestore isa_restore;
  Problem p;
  p.M = 70, p.N = 90, p.K = 130, p.tb = true, p.epilogue = Epilogue::Bias;
  const Operands o = make_operands(p, 77);
  for (Isa isa : available_isas()) {
    if (isa == Isa::Avx512) continue;
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    CHECK_FALSE(bf16_gemm_available());
    CHECK(effective_precision(Precision::Bf16) == Precision::Fp32);
    const std::vector<float> a = run(p, o, Precision::Bf16), b = run(p, o, Precision::Fp32);
    CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
    CHECK(bf16_dot_peak_probe(10, nullptr) == 0);  // sink never touched when unavailable
  }
}

TEST_CASE("bf16: cpuid's AVX512_BF16 agrees with /proc/cpuinfo") {
  std::ifstream in("/proc/cpuinfo");
  if (!in) {
    MESSAGE("skipped: no /proc/cpuinfo");
    return;
  }
  std::string line;
  bool flag = false, avx512f = false;
  while (std::getline(in, line))
    if (line.rfind("flags", 0) == 0) {
      flag = line.find(" avx512_bf16") != std::string::npos;
      avx512f = line.find(" avx512f") != std::string::npos;
      break;
    }
  CAPTURE(flag);
  if (cpu_max_isa() == Isa::Avx512 || !avx512f) CHECK(cpu_has_avx512_bf16() == flag);
}

TEST_CASE("bf16: dot-product probe counts 4 flops per fp32 lane per vdpbf16ps") {
  if (!need_bf16()) return;
  float sink = 0;
  CHECK(bf16_dot_peak_probe(100, &sink) == 100 * 12 * 4 * 16);
  CHECK(std::isfinite(sink));
}

TEST_CASE("precision: layer_gemm follows the layer precision, linear and conv1d under PrecisionScope") {
  CHECK(layer_precision() == Precision::Fp32);  // the default
  CHECK(std::string(precision_name(Precision::Bf16)) == "bf16");
  CHECK(parse_precision("fp32") == Precision::Fp32);
  CHECK(parse_precision("bf16") == Precision::Bf16);
  CHECK_THROWS_WITH_AS(parse_precision("fp16"), doctest::Contains("expected fp32 or bf16"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(parse_precision_setting("half", "config.json: train.precision"),
                       doctest::Contains("config.json: train.precision: unknown precision 'half'"),
                       std::invalid_argument);

  const Tensor x = test::uniform_tensor(Shape{3, 40, 70}, 1), w = test::uniform_tensor(Shape{50, 70}, 2),
               b = test::uniform_tensor(Shape{50}, 3);
  // fp32: linear is exactly gemm_ex's fp32 call.
  const Tensor y32 = linear(x, w, b);
  std::vector<float> want(120 * 50);
  gemm_ex(false, true, 120, 50, 70, 1.0f, x.data(), 70, w.data(), 70, 0.0f, want.data(), 50, Epilogue::Bias,
          b.data());
  CHECK(std::memcmp(y32.data(), want.data(), want.size() * sizeof(float)) == 0);
  {
    PrecisionScope scope(Precision::Bf16);
    CHECK(layer_precision() == Precision::Bf16);
    Precision other_thread = Precision::Bf16;
    std::thread([&] { other_thread = layer_precision(); }).join();
    CHECK(other_thread == Precision::Fp32);  // per thread: another thread keeps its own (the default)
    const Tensor y16 = linear(x, w, b);
    gemm_ex(false, true, 120, 50, 70, 1.0f, x.data(), 70, w.data(), 70, 0.0f, want.data(), 50, Epilogue::Bias,
            b.data(), Precision::Bf16);
    CHECK(std::memcmp(y16.data(), want.data(), want.size() * sizeof(float)) == 0);
    if (bf16_gemm_available()) CHECK(std::memcmp(y16.data(), y32.data(), want.size() * sizeof(float)) != 0);
    // conv1d's GEMMs too: forward within bf16's bound of the fp32 result (|y| sums of <= 70*3 terms in [-1, 1]).
    const Tensor xc = test::uniform_tensor(Shape{2, 8, 33}, 4), wc = test::uniform_tensor(Shape{6, 8, 3}, 5);
    const Tensor c16 = conv1d(xc, wc, Tensor(), 1, 1, 1);
    {
      PrecisionScope inner(Precision::Fp32);
      const Tensor c32 = conv1d(xc, wc, Tensor(), 1, 1, 1);
      double worst = 0;
      for (int64_t i = 0; i < c32.numel(); ++i)
        worst = std::max(worst, double(std::fabs(c16.data()[i] - c32.data()[i])));
      CHECK(worst <= 24.0 * (kBf16ProductRel + 1e-5));  // S <= 24 (8 channels x 3 taps, |a b| <= 1)
      if (bf16_gemm_available()) CHECK(worst > 0);
    }
    CHECK(layer_precision() == Precision::Bf16);
  }
  CHECK(layer_precision() == Precision::Fp32);  // restored
  const Tensor again = linear(x, w, b);
  CHECK(std::memcmp(again.data(), y32.data(), want.size() * sizeof(float)) == 0);
}

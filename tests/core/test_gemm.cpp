// The float GEMM (core/kernels/gemm.h) against gemm_reference computed in double: awkward shapes
// (edge tiles, the direct/packed boundary, shapes crossing each ISA's cache blocks), all four
// transpose combinations, leading dimensions above the minimum (padding must stay untouched),
// alpha/beta (beta == 0 never reads C: NaN-filled C gives finite output), the bias / bias+ReLU
// epilogue, K == 0 / alpha == 0, every ISA level the CPU has, bit-identical results for 1 and 2
// threads, and argument errors. Tolerance: |c - ref| <= 2e-6 * (K + 1) + 1e-5 |ref| for inputs in
// [-1, 1] (float rounding of a K-term sum; a wrong or missing term is off by ~0.1 or more).
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/kernels/gemm.h"
#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "tests/support/check.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kSentinel = -12345.5f;  // fills C's padding columns (ldc > N): must survive

// One GEMM problem: op(A) [M, K], op(B) [K, N], C [M, N] with leading dimensions >= the minimum.
struct Problem {
  bool ta = false, tb = false;
  int64_t M = 1, N = 1, K = 1;
  int64_t lda_pad = 0, ldb_pad = 0, ldc_pad = 0;
  float alpha = 1.0f, beta = 0.0f;
  Epilogue epilogue = Epilogue::None;

  int64_t lda() const { return (ta ? M : K) + lda_pad; }
  int64_t ldb() const { return (tb ? K : N) + ldb_pad; }
  int64_t ldc() const { return N + ldc_pad; }
  std::string str() const {
    return "M=" + std::to_string(M) + " N=" + std::to_string(N) + " K=" + std::to_string(K) + " ta=" +
           std::to_string(ta) + " tb=" + std::to_string(tb) + " lda=" + std::to_string(lda()) +
           " ldb=" + std::to_string(ldb()) + " ldc=" + std::to_string(ldc()) + " alpha=" +
           std::to_string(alpha) + " beta=" + std::to_string(beta) + " epilogue=" +
           std::to_string(static_cast<int>(epilogue));
  }
};

struct Operands {
  std::vector<float> A, B, C0, bias;  // C0: C before the call (NaN when beta == 0), sentinel padding
};

Operands make_operands(const Problem& p, uint64_t seed) {
  Operands o;
  const int64_t a_rows = p.ta ? p.K : p.M, b_rows = p.tb ? p.N : p.K;
  o.A = test::uniform_floats(a_rows * p.lda(), seed * 4 + 1);
  o.B = test::uniform_floats(b_rows * p.ldb(), seed * 4 + 2);
  o.C0 = test::uniform_floats(p.M * p.ldc(), seed * 4 + 3);
  o.bias = test::uniform_floats(p.N, seed * 4 + 4);
  for (int64_t i = 0; i < p.M; ++i)
    for (int64_t j = 0; j < p.ldc(); ++j) {
      float& c = o.C0[i * p.ldc() + j];
      if (j >= p.N) c = kSentinel;
      else if (p.beta == 0.0f) c = kNaN;
    }
  return o;
}

// ref[M, N] = epi(alpha op(A) op(B) + beta C0 (+ bias)) in double.
std::vector<double> reference(const Problem& p, const Operands& o) {
  std::vector<double> A(o.A.begin(), o.A.end()), B(o.B.begin(), o.B.end());
  std::vector<double> C(static_cast<size_t>(p.M * p.N));
  for (int64_t i = 0; i < p.M; ++i)
    for (int64_t j = 0; j < p.N; ++j) C[i * p.N + j] = o.C0[i * p.ldc() + j];
  gemm_reference<double>(p.ta, p.tb, p.M, p.N, p.K, p.alpha, A.data(), p.lda(), B.data(), p.ldb(), p.beta,
                         C.data(), p.N);
  if (p.epilogue != Epilogue::None)
    for (int64_t i = 0; i < p.M; ++i)
      for (int64_t j = 0; j < p.N; ++j) {
        double& c = C[i * p.N + j];
        c += o.bias[j];
        if (p.epilogue == Epilogue::BiasRelu && c < 0) c = 0;
      }
  return C;
}

std::vector<float> run_gemm(const Problem& p, const Operands& o) {
  std::vector<float> C = o.C0;
  if (p.epilogue == Epilogue::None)
    gemm(p.ta, p.tb, p.M, p.N, p.K, p.alpha, o.A.data(), p.lda(), o.B.data(), p.ldb(), p.beta, C.data(), p.ldc());
  else
    gemm_ex(p.ta, p.tb, p.M, p.N, p.K, p.alpha, o.A.data(), p.lda(), o.B.data(), p.ldb(), p.beta, C.data(),
            p.ldc(), p.epilogue, o.bias.data());
  return C;
}

// Compares the [M, N] part with the reference and checks the padding kept its sentinel.
void check_against_reference(const Problem& p, const std::vector<float>& C, const std::vector<double>& ref) {
  std::vector<float> valid(static_cast<size_t>(p.M * p.N));
  bool padding_intact = true;
  for (int64_t i = 0; i < p.M; ++i)
    for (int64_t j = 0; j < p.ldc(); ++j) {
      const float c = C[i * p.ldc() + j];
      if (j < p.N) valid[i * p.N + j] = c;
      else if (!(c == kSentinel)) padding_intact = false;
    }
  INFO(p.str());
  CHECK_ALLCLOSE_ARRAYS(valid.data(), ref.data(), p.M * p.N, 2e-6 * static_cast<double>(p.K + 1), 1e-5);
  CHECK(padding_intact);
}

// Runs p on every ISA level against one reference.
void check_every_isa(const Problem& p, uint64_t seed) {
  const Operands o = make_operands(p, seed);
  const std::vector<double> ref = reference(p, o);
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    check_against_reference(p, run_gemm(p, o), ref);
  }
}

}  // namespace

TEST_CASE("gemm: awkward shapes, all transposes, every ISA (direct and packed paths)") {
  const int64_t sizes[] = {1, 3, 17, 255};
  uint64_t seed = 1;
  for (int64_t M : sizes)
    for (int64_t N : sizes)
      for (int64_t K : sizes)
        for (int t = 0; t < 4; ++t) {
          Problem p;
          p.M = M, p.N = N, p.K = K, p.ta = t & 1, p.tb = (t >> 1) & 1;
          // Alternate tight and padded leading dimensions.
          if ((M + N + K + t) % 2) p.lda_pad = 3, p.ldb_pad = 5, p.ldc_pad = 2;
          check_every_isa(p, seed++);
        }
  // 513 in each position (two K blocks for every ISA's kc).
  const int64_t big[][3] = {{513, 3, 17}, {3, 513, 255}, {17, 255, 513}, {255, 17, 513}, {513, 513, 3}};
  for (const auto& s : big)
    for (int t = 0; t < 4; ++t) {
      Problem p;
      p.M = s[0], p.N = s[1], p.K = s[2], p.ta = t & 1, p.tb = (t >> 1) & 1;
      p.lda_pad = 1, p.ldc_pad = 3;
      check_every_isa(p, seed++);
    }
}

TEST_CASE("gemm: shapes crossing each ISA's register tile and cache blocks") {
  test::IsaRestore restore;
  uint64_t seed = 1000;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    const GemmBlocking b = gemm_blocking();
    CHECK(b.mr >= 1);
    CHECK(b.nr >= 1);
    CHECK(b.kc >= 1);
    CHECK(b.mc % b.mr == 0);
    // Two and a bit A blocks and K blocks; one and a bit B blocks with a thin M.
    const int64_t shapes[][3] = {{2 * b.mc + 5, 2 * b.nr + 3, 2 * b.kc + 3},
                                 {b.mr + 1, b.nc + b.nr + 1, b.kc + 1},
                                 {b.mr - 1 > 0 ? b.mr - 1 : 1, b.nr - 1 > 0 ? b.nr - 1 : 1, 3 * b.kc}};
    for (const auto& s : shapes)
      for (int t : {0, 3}) {
        Problem p;
        p.M = s[0], p.N = s[1], p.K = s[2], p.ta = t & 1, p.tb = (t >> 1) & 1;
        p.alpha = 0.75f, p.beta = -1.5f, p.ldb_pad = 4, p.ldc_pad = 1;
        p.epilogue = t == 0 ? Epilogue::BiasRelu : Epilogue::None;
        const Operands o = make_operands(p, seed++);
        check_against_reference(p, run_gemm(p, o), reference(p, o));
      }
  }
}

TEST_CASE("gemm: alpha, beta and padded leading dimensions") {
  uint64_t seed = 2000;
  const int64_t shapes[][3] = {{37, 45, 29}, {70, 50, 300}};
  for (const auto& s : shapes)
    for (float alpha : {1.0f, -0.5f, 2.0f})
      for (float beta : {0.0f, 1.0f, -1.5f})
        for (int t = 0; t < 4; ++t) {
          Problem p;
          p.M = s[0], p.N = s[1], p.K = s[2], p.ta = t & 1, p.tb = (t >> 1) & 1;
          p.alpha = alpha, p.beta = beta, p.lda_pad = 7, p.ldb_pad = 9, p.ldc_pad = 16;
          check_every_isa(p, seed++);
        }
}

TEST_CASE("gemm: beta == 0 with NaN-filled C gives finite output") {
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    for (int64_t n : {5, 200}) {
      Problem p;
      p.M = n, p.N = n + 1, p.K = n + 2;
      const Operands o = make_operands(p, 77);  // C0 is all NaN (beta == 0)
      const std::vector<float> C = run_gemm(p, o);
      bool all_finite = true;
      for (float c : C) all_finite = all_finite && std::isfinite(c);
      CHECK(all_finite);
    }
  }
}

TEST_CASE("gemm_ex: bias and bias+ReLU epilogues, every ISA") {
  uint64_t seed = 3000;
  const int64_t shapes[][3] = {{5, 7, 9}, {1, 33, 1}, {60, 77, 300}, {130, 513, 17}};
  for (const auto& s : shapes)
    for (Epilogue e : {Epilogue::Bias, Epilogue::BiasRelu})
      for (float beta : {0.0f, 0.5f})
        for (int t = 0; t < 4; ++t) {
          Problem p;
          p.M = s[0], p.N = s[1], p.K = s[2], p.ta = t & 1, p.tb = (t >> 1) & 1;
          p.beta = beta, p.alpha = 1.25f, p.epilogue = e, p.ldc_pad = 3;
          check_every_isa(p, seed++);
        }
  // Epilogue None ignores the bias pointer.
  Problem p;
  p.M = 20, p.N = 30, p.K = 40, p.epilogue = Epilogue::None;
  const Operands o = make_operands(p, 9);
  std::vector<float> with_ex = o.C0, plain = o.C0;
  gemm_ex(false, false, p.M, p.N, p.K, 1.0f, o.A.data(), p.lda(), o.B.data(), p.ldb(), 0.0f, with_ex.data(), p.ldc(),
          Epilogue::None, o.bias.data());
  gemm(false, false, p.M, p.N, p.K, 1.0f, o.A.data(), p.lda(), o.B.data(), p.ldb(), 0.0f, plain.data(), p.ldc());
  CHECK(std::memcmp(with_ex.data(), plain.data(), plain.size() * sizeof(float)) == 0);
}

TEST_CASE("gemm: K == 0 and alpha == 0 scale C and read neither A nor B") {
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    const int64_t M = 9, N = 21, K = 300;
    std::vector<float> A(M * K, kNaN), B(K * N, kNaN);
    const std::vector<float> C0 = test::uniform_floats(M * N, 5), bias = test::uniform_floats(N, 6);
    for (float beta : {0.0f, 1.0f, -2.0f}) {
      std::vector<float> C = C0, expect(M * N);
      for (int64_t i = 0; i < M * N; ++i) expect[i] = beta == 0.0f ? 0.0f : beta * C0[i];
      gemm(false, false, M, N, K, 0.0f, A.data(), K, B.data(), N, beta, C.data(), N);  // alpha == 0
      CHECK_ALLCLOSE_ARRAYS(C.data(), expect.data(), M * N, 0.0, 0.0);
      C = C0;
      gemm(false, false, M, N, 0, 1.0f, nullptr, 1, nullptr, N, beta, C.data(), N);  // K == 0
      CHECK_ALLCLOSE_ARRAYS(C.data(), expect.data(), M * N, 0.0, 0.0);
      C = C0;
      gemm_ex(true, true, M, N, 0, 1.0f, nullptr, M, nullptr, 1, beta, C.data(), N, Epilogue::BiasRelu,
              bias.data());
      for (int64_t i = 0; i < M * N; ++i) {
        const float v = expect[i] + bias[i % N];
        expect[i] = v > 0.0f ? v : 0.0f;
      }
      CHECK_ALLCLOSE_ARRAYS(C.data(), expect.data(), M * N, 0.0, 0.0);
    }
    // M == 0 or N == 0: nothing to do, nothing touched.
    float c = 3.0f;
    gemm(false, false, 0, 1, 5, 1.0f, A.data(), 5, B.data(), 1, 0.0f, &c, 1);
    gemm(false, false, 1, 0, 5, 1.0f, A.data(), 5, B.data(), 1, 0.0f, &c, 1);
    CHECK(c == 3.0f);
  }
}

TEST_CASE("gemm: bit-identical results with 1 and 2 threads, every ISA") {
  test::IsaRestore isa_restore;
  test::ThreadRestore thread_restore;
  uint64_t seed = 4000;
  // Row split, column split (thin M, wide N), several K blocks, and a shape near the threshold.
  const int64_t shapes[][3] = {{200, 150, 600}, {20, 2000, 100}, {513, 255, 17}, {100, 100, 100}};
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    for (const auto& s : shapes)
      for (int t = 0; t < 4; ++t) {
        Problem p;
        p.M = s[0], p.N = s[1], p.K = s[2], p.ta = t & 1, p.tb = (t >> 1) & 1;
        p.beta = t == 2 ? 0.5f : 0.0f;
        p.epilogue = t == 1 ? Epilogue::BiasRelu : Epilogue::None;
        p.ldc_pad = 5;
        INFO(p.str());
        const Operands o = make_operands(p, seed++);
        set_num_threads(1);
        const std::vector<float> one = run_gemm(p, o);
        set_num_threads(2);
        const std::vector<float> two = run_gemm(p, o);
        CHECK(std::memcmp(one.data(), two.data(), one.size() * sizeof(float)) == 0);
      }
  }
}

TEST_CASE("gemm: misuse throws naming the function and the argument") {
  std::vector<float> A(64, 0.0f), B(64, 0.0f), C(64, 0.0f);
  auto message_of = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  // A [4, 8] non-transposed needs lda >= K = 8.
  std::string m = message_of([&] { gemm(false, false, 4, 4, 8, 1.0f, A.data(), 4, B.data(), 4, 0.0f, C.data(), 4); });
  CHECK(m.find("gemm") != std::string::npos);
  CHECK(m.find("lda") != std::string::npos);
  CHECK(m.find("got lda = 4") != std::string::npos);
  m = message_of([&] { gemm(false, true, 4, 4, 8, 1.0f, A.data(), 8, B.data(), 4, 0.0f, C.data(), 4); });
  CHECK(m.find("ldb") != std::string::npos);
  m = message_of([&] { gemm(false, false, 4, 4, 4, 1.0f, A.data(), 4, B.data(), 4, 0.0f, C.data(), 3); });
  CHECK(m.find("ldc") != std::string::npos);
  m = message_of([&] { gemm(false, false, -1, 4, 4, 1.0f, A.data(), 4, B.data(), 4, 0.0f, C.data(), 4); });
  CHECK(m.find("sizes") != std::string::npos);
  m = message_of([&] {
    gemm_ex(false, false, 4, 4, 4, 1.0f, A.data(), 4, B.data(), 4, 0.0f, C.data(), 4, Epilogue::Bias, nullptr);
  });
  CHECK(m.find("gemm_ex") != std::string::npos);
  CHECK(m.find("bias") != std::string::npos);
  m = message_of([&] { gemm(false, false, 4, 4, 4, 1.0f, nullptr, 4, B.data(), 4, 0.0f, C.data(), 4); });
  CHECK(m.find("null") != std::string::npos);
  std::vector<double> Ad(64), Bd(64), Cd(64);
  m = message_of([&] { gemm(true, false, 4, 4, 8, 1.0, Ad.data(), 2, Bd.data(), 4, 0.0, Cd.data(), 4); });
  CHECK(m.find("lda") != std::string::npos);
}

TEST_CASE("gemm: double version matches gemm_reference") {
  uint64_t seed = 5000;
  for (int t = 0; t < 4; ++t)
    for (double beta : {0.0, 0.5}) {
      const bool ta = t & 1, tb = (t >> 1) & 1;
      const int64_t M = 13, N = 18, K = 23;
      const int64_t lda = (ta ? M : K) + 2, ldb = (tb ? K : N) + 1, ldc = N + 3;
      std::vector<float> af = test::uniform_floats((ta ? K : M) * lda, seed++), bf = test::uniform_floats((tb ? N : K) * ldb, seed++),
                         cf = test::uniform_floats(M * ldc, seed++);
      std::vector<double> A(af.begin(), af.end()), B(bf.begin(), bf.end()), C(cf.begin(), cf.end()), ref = C;
      gemm(ta, tb, M, N, K, -1.5, A.data(), lda, B.data(), ldb, beta, C.data(), ldc);
      gemm_reference(ta, tb, M, N, K, -1.5, A.data(), lda, B.data(), ldb, beta, ref.data(), ldc);
      CHECK_ALLCLOSE_ARRAYS(C.data(), ref.data(), M * ldc, 1e-12, 1e-12);
    }
}

TEST_CASE("gemm: fma_peak_probe counts 12 vector FMAs per iteration") {
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    const int64_t lanes = isa == Isa::Avx512 ? 16 : isa == Isa::Avx2 ? 8 : 1;
    float sink = 0.0f;
    CHECK(fma_peak_probe(1000, &sink) == 1000 * 12 * 2 * lanes);
    CHECK(std::isfinite(sink));
    CHECK(sink != 0.0f);
  }
}

// The AVX-512 direct kernel (isa_gemm.cpp direct: column panels of 2 vectors, then the last
// columns as masked vectors) computes each column past the panels as one FMA chain over k
// ascending with the scalar epilogue's order (alpha * acc, then + beta c as an FMA, + bias,
// ReLU): bit for bit what direct_element, which those columns used before, gives. Checked
// against that chain written with std::fma on widths 1..40 (masked tails alone and after full
// panels), rows 1..17 (8-row tiles and single rows), beta 0 / 1 / 0.5, bias and ReLU; the
// panels' columns against the reference within the suite's tolerance (their epilogue may fuse
// alpha acc + c); C's padding untouched. Skipped without AVX-512.
TEST_CASE("gemm: the AVX-512 direct kernel's masked tail columns are direct_element's FMA chain, bit for bit") {
  bool has512 = false;
  for (Isa isa : available_isas()) has512 = has512 || isa == Isa::Avx512;
  if (!has512) {
    MESSAGE("skipped: this CPU has no AVX-512");
    return;
  }
  const SgemmIsaKernels& k = isa_avx512::kSgemmKernels;
  Rng rng(41);
  int64_t cases = 0;
  for (int64_t M : {1, 3, 8, 9, 16, 17})
    for (int64_t N = 1; N <= 40; N += (N < 34 ? 1 : 3))
      for (float beta : {0.0f, 1.0f, 0.5f}) {
        const int64_t K = 13, lda = K + 2, ldb = N + 1, ldc = N + 3;
        std::vector<float> A(static_cast<size_t>(M * lda)), B(static_cast<size_t>(K * ldb)), C(static_cast<size_t>(M * ldc)),
            bias(static_cast<size_t>(N));
        for (float& x : A) x = rng.uniform(-1.0f, 1.0f);
        for (float& x : B) x = rng.uniform(-1.0f, 1.0f);
        for (float& x : C) x = rng.uniform(-1.0f, 1.0f);
        for (float& x : bias) x = rng.uniform(-1.0f, 1.0f);
        const bool relu = (N + M) % 2 == 0;
        const float alpha = 0.75f;
        std::vector<float> want = C;
        for (int64_t i = 0; i < M; ++i)
          for (int64_t j = 0; j < N; ++j) {
            float acc = 0.0f;
            for (int64_t kk = 0; kk < K; ++kk) acc = std::fma(A[i * lda + kk], B[kk * ldb + j], acc);
            float r = alpha * acc;
            if (beta != 0.0f) r = std::fma(beta, want[i * ldc + j], r);
            r += bias[j];
            if (relu) r = r > 0.0f ? r : 0.0f;
            want[i * ldc + j] = r;
          }
        k.direct(false, M, N, K, alpha, A.data(), lda, B.data(), ldb, beta, C.data(), ldc, bias.data(), relu ? 1 : 0);
        CAPTURE(M);
        CAPTURE(N);
        CAPTURE(beta);
        const int64_t panels = N / 32 * 32;  // columns in full 2-vector panels
        bool tail_exact = true, panels_close = true, padding_intact = true;
        for (int64_t i = 0; i < M; ++i)
          for (int64_t j = 0; j < ldc; ++j) {
            const float got = C[i * ldc + j], w = want[i * ldc + j];
            if (j >= N) padding_intact = padding_intact && std::memcmp(&got, &w, sizeof got) == 0;
            else if (j >= panels) tail_exact = tail_exact && std::memcmp(&got, &w, sizeof got) == 0;
            else panels_close = panels_close && std::fabs(got - w) <= 1e-5f * (1.0f + std::fabs(w));
          }
        CHECK(tail_exact);
        CHECK(panels_close);
        CHECK(padding_intact);
        ++cases;
      }
  CHECK(cases > 300);
}

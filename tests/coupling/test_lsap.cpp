// The exact assignment solver: brute force on thousands of small matrices, scipy's optimal costs
// at n = 64, 256, 512, the dual certificate on every random instance, ISA bit-identity, the
// kernels against their scalar copy, tie rules and errors.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/kernels/isa.h"
#include "core/rng.h"
#include "coupling/kernels.h"
#include "coupling/lsap.h"
#include "tests/coupling/lsap_instances.h"
#include "tests/support/fixture.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

// Random [n, m] matrix of one of several flavours (ties, negatives, magnitudes).
std::vector<float> random_matrix(Rng& rng, int64_t n, int64_t m, int flavour) {
  std::vector<float> c(static_cast<size_t>(n * m));
  for (float& x : c) {
    switch (flavour) {
      case 0: x = rng.uniform(); break;                                   // [0, 1)
      case 1: x = static_cast<float>(rng.below(3)); break;                // {0, 1, 2}: ties everywhere
      case 2: x = static_cast<float>(rng.below(10)) - 5.0f; break;        // negative integers
      case 3: x = rng.uniform(-1.0f, 1.0f) * 1.0e6f; break;               // large magnitude
      default: x = 1000.0f + static_cast<float>(rng.below(4)) * 0.125f;   // large offset, small spread
    }
  }
  return c;
}

// Certificate tolerance, relative to max(1, max |cost|) (LsapCertificate::ok); the potentials
// are sums of O(n) double updates, so errors stay ~1e-13 of the scale at these sizes.
constexpr double kCertTol = 1e-9;

void check_certificate(const std::vector<float>& c, int64_t n, int64_t m, const LsapResult& r) {
  const LsapCertificate cert = check_lsap_certificate(c.data(), n, m, r);
  INFO("n = ", n, ", m = ", m, ": ", cert.problem, " total_error ", cert.total_error, " dual_infeasibility ",
       cert.dual_infeasibility, " slackness ", cert.slackness_error, " free potentials ",
       cert.free_potential_error, " gap ", cert.duality_gap, " scale ", cert.scale);
  CHECK(cert.ok(kCertTol));
}

}  // namespace

TEST_CASE("lsap: brute force over all injective maps, thousands of small matrices") {
  // Square and rectangular (both orientations), n, m <= 7, five flavours with and without the
  // warm start; plus 8 x 8 squares. Totals must match the enumeration within 1e-12 of the scale
  // (the enumeration sums in another order when n > m); every certificate must hold.
  Rng rng(20240601);
  int instances = 0;
  for (int it = 0; it < 3000; ++it) {
    const int64_t n = 1 + static_cast<int64_t>(rng.below(7)), m = 1 + static_cast<int64_t>(rng.below(7));
    const int flavour = static_cast<int>(rng.below(5));
    const std::vector<float> c = random_matrix(rng, n, m, flavour);
    const double best = linear_sum_assignment_brute_force(c.data(), n, m);
    double scale = 1.0;
    for (float x : c) scale = std::max(scale, std::fabs(static_cast<double>(x)));
    for (const bool warm : {true, false}) {
      LsapOptions opt;
      opt.warm_start = warm;
      const LsapResult r = linear_sum_assignment(c.data(), n, m, opt);
      INFO("instance ", it, " [", n, ", ", m, "] flavour ", flavour, " warm start ", warm);
      CHECK(std::fabs(r.total_cost - best) <= 1e-12 * scale * static_cast<double>(std::min(n, m)));
      check_certificate(c, n, m, r);
    }
    ++instances;
  }
  for (int it = 0; it < 150; ++it) {
    const int flavour = it % 5;
    const std::vector<float> c = random_matrix(rng, 8, 8, flavour);
    const double best = linear_sum_assignment_brute_force(c.data(), 8, 8);
    const LsapResult r = linear_sum_assignment(c.data(), 8, 8);
    INFO("8 x 8 instance ", it, " flavour ", flavour);
    CHECK(r.total_cost == doctest::Approx(best).epsilon(1e-12).scale(1.0));
    check_certificate(c, 8, 8, r);
    ++instances;
  }
  CHECK(instances == 3150);
}

TEST_CASE("lsap: scipy's optimal costs at n = 64, 256, 512 (fixture coupling_lsap.mfx)") {
  // Matrices rebuilt from seeds (tests/fixtures/gen_coupling.py); every entry and every sum is
  // exact in double, so the optimum is one number: we require the 1e-5 relative agreement the
  // issue asks for, and also exact equality (any difference would be a real suboptimality).
  test::Fixture fx("coupling_lsap.mfx");
  const int count = static_cast<int>(fx["count"].data[0]);
  REQUIRE(count >= 10);
  for (int i = 0; i < count; ++i) {
    const std::string p = "i" + std::to_string(i) + "_";
    const auto& meta = fx[p + "meta"].data;
    const int kind = static_cast<int>(meta[0]);
    const uint64_t seed = static_cast<uint64_t>(meta[1]);
    const int64_t n = static_cast<int64_t>(meta[2]), m = static_cast<int64_t>(meta[3]),
                  param = static_cast<int64_t>(meta[4]);
    INFO("instance ", i, ": kind ", kind, " seed ", seed, " [", n, ", ", m, "]");
    const std::vector<float> c = test::make_lsap_instance(kind, seed, n, m, param);
    // The generator reproduces Python's matrix.
    double sum = 0.0;
    for (float x : c) sum += x;
    CHECK(sum == fx[p + "sum"].data[0]);
    bool row0_equal = true;
    for (int64_t j = 0; j < m; ++j) row0_equal = row0_equal && c[j] == fx[p + "row0"].data[j];
    CHECK(row0_equal);
    const double scipy_cost = fx[p + "cost"].data[0];
    double scipy_on_ours = 0.0;
    for (int64_t r = 0; r < n; ++r) {
      const int64_t j = static_cast<int64_t>(fx[p + "col_for_row"].data[r]);
      if (j >= 0) scipy_on_ours += c[r * m + j];
    }
    CHECK(scipy_on_ours == scipy_cost);
    for (const bool warm : {true, false}) {
      LsapOptions opt;
      opt.warm_start = warm;
      const LsapResult r = linear_sum_assignment(c.data(), n, m, opt);
      INFO("warm start ", warm);
      CHECK(std::fabs(r.total_cost - scipy_cost) <= 1e-5 * std::fabs(scipy_cost));
      CHECK(r.total_cost == scipy_cost);
      check_certificate(c, n, m, r);
    }
  }
}

TEST_CASE("lsap: dual certificate on random mid-size instances") {
  // Uniform, integer (ties), grid (squared Euclidean) and negative costs, square and
  // rectangular; warm start on and off must reach the same optimum.
  Rng rng(7);
  struct Size {
    int64_t n, m;
  };
  const Size sizes[] = {{33, 33}, {100, 100}, {128, 200}, {200, 128}, {257, 257}, {1, 300}, {300, 1}};
  for (const Size s : sizes) {
    for (int flavour = 0; flavour < 6; ++flavour) {
      std::vector<float> c = flavour < 5 ? random_matrix(rng, s.n, s.m, flavour)
                                         : test::make_lsap_instance(test::kGrid, rng.next_u64(), s.n, s.m, 6);
      LsapOptions warm, cold;
      cold.warm_start = false;
      const LsapResult a = linear_sum_assignment(c.data(), s.n, s.m, warm);
      const LsapResult b = linear_sum_assignment(c.data(), s.n, s.m, cold);
      INFO("[", s.n, ", ", s.m, "] flavour ", flavour);
      check_certificate(c, s.n, s.m, a);
      check_certificate(c, s.n, s.m, b);
      double scale = 1.0;
      for (float x : c) scale = std::max(scale, std::fabs(static_cast<double>(x)));
      CHECK(std::fabs(a.total_cost - b.total_cost) <= 1e-9 * scale);
    }
  }
}

TEST_CASE("lsap: results are bit-identical at every ISA level") {
  test::IsaRestore restore;
  const int64_t sizes[] = {1, 3, 7, 15, 16, 17, 33, 255, 513};
  for (const int64_t n : sizes) {
    for (const int kind : {test::kUniform, test::kInteger}) {
      const int64_t m = n == 513 ? 513 : n + n / 3;  // rectangular except the largest
      for (const int64_t rows : {n, m}) {
        const int64_t cols = rows == n ? m : n;
        const std::vector<float> c = test::make_lsap_instance(kind, 99 + n, rows, cols, 4);
        set_isa_for_testing(Isa::Scalar);
        const LsapResult ref = linear_sum_assignment(c.data(), rows, cols);
        for (const Isa isa : available_isas()) {
          set_isa_for_testing(isa);
          const LsapResult r = linear_sum_assignment(c.data(), rows, cols);
          INFO(isa_name(isa), " [", rows, ", ", cols, "] kind ", kind);
          CHECK(r.col_for_row == ref.col_for_row);
          CHECK(r.row_for_col == ref.row_for_col);
          CHECK(std::memcmp(r.u.data(), ref.u.data(), sizeof(double) * ref.u.size()) == 0);
          CHECK(std::memcmp(r.v.data(), ref.v.data(), sizeof(double) * ref.v.size()) == 0);
          CHECK(r.path_steps == ref.path_steps);
        }
        if (rows == cols) break;
      }
    }
  }
}

TEST_CASE("lsap: solver kernels equal their scalar copy at every ISA level (awkward lengths)") {
  test::IsaRestore restore;
  Rng rng(3);
  for (const int64_t m : test::kAwkwardSizes) {
    // Integer costs make ties; some columns visited (v = -inf, spc = +inf), some assigned.
    std::vector<float> row(m);
    std::vector<double> v(m), pen(m), spc0(m), path0(m), col_min0(m), col_arg0(m);
    for (int64_t j = 0; j < m; ++j) {
      row[j] = static_cast<float>(rng.below(5));
      const bool visited = rng.below(4) == 0;
      v[j] = visited ? -INFINITY : static_cast<double>(rng.below(3)) * 0.5;
      pen[j] = rng.below(3) == 0 ? 0.0 : INFINITY;
      spc0[j] = visited ? INFINITY : (rng.below(2) ? INFINITY : static_cast<double>(rng.below(6)));
      path0[j] = static_cast<double>(rng.below(50));
      col_min0[j] = static_cast<double>(rng.below(6));
      col_arg0[j] = static_cast<double>(rng.below(9));
    }
    struct Out {
      std::vector<double> spc, path, col_min, col_arg;
      int64_t ca = 0, cf = 0, j1 = 0, j2 = 0, bad = 0;
      double ma = 0, mf = 0, m1 = 0, m2 = 0;
    };
    auto run = [&](Isa isa) {
      set_isa_for_testing(isa);
      Out o{spc0, path0, col_min0, col_arg0};
      kernels::lsap_relax(row.data(), v.data(), pen.data(), o.spc.data(), o.path.data(), m, 0.25, 77.0, &o.ca,
                          &o.ma, &o.cf, &o.mf);
      std::vector<double> vfin(v);
      for (double& x : vfin)
        if (std::isinf(x)) x = 0.0;
      kernels::lsap_row_two_min(row.data(), vfin.data(), m, &o.m1, &o.j1, &o.m2, &o.j2);
      kernels::lsap_column_min_update(row.data(), m, 5.0, o.col_min.data(), o.col_arg.data());
      std::vector<float> bad_row(row);
      bad_row[m / 2] = NAN;
      o.bad = kernels::first_nonfinite(bad_row.data(), m) * 1000 + kernels::first_nonfinite(row.data(), m);
      return o;
    };
    const Out ref = run(Isa::Scalar);
    // The scalar copy against a direct transcription of the formulas.
    {
      std::vector<double> spc(spc0), path(path0);
      double best = INFINITY, fbest = INFINITY;
      int64_t bi = -1, fbi = -1;
      for (int64_t j = 0; j < m; ++j) {
        const double r = (0.25 + row[j]) - v[j];
        if (r < spc[j]) spc[j] = r, path[j] = 77.0;
        if (spc[j] < best) best = spc[j], bi = j;
        if (spc[j] + pen[j] < fbest) fbest = spc[j] + pen[j], fbi = j;
      }
      CHECK(ref.spc == spc);
      CHECK(ref.path == path);
      CHECK(ref.ca == bi);
      CHECK(ref.cf == fbi);
      CHECK(ref.bad == (m / 2) * 1000 - 1);
    }
    for (const Isa isa : available_isas()) {
      const Out o = run(isa);
      INFO(isa_name(isa), " m = ", m);
      CHECK(o.spc == ref.spc);
      CHECK(o.path == ref.path);
      CHECK(o.ca == ref.ca);
      CHECK(o.ma == ref.ma);
      CHECK(o.cf == ref.cf);
      CHECK(o.mf == ref.mf);
      CHECK(o.j1 == ref.j1);
      CHECK(o.j2 == ref.j2);
      CHECK(o.m1 == ref.m1);
      CHECK(o.m2 == ref.m2);
      CHECK(o.col_min == ref.col_min);
      CHECK(o.col_arg == ref.col_arg);
      CHECK(o.bad == ref.bad);
    }
  }
}

TEST_CASE("lsap: tie rule (free column first, then lowest index) is deterministic") {
  // All-equal costs without the warm start: row 0 takes column 0, row 1 the tied free column 1,
  // and each later row's search ends at the lowest free column: the identity.
  LsapOptions cold;
  cold.warm_start = false;
  const std::vector<float> zeros(5 * 7, 0.0f);
  const LsapResult r = linear_sum_assignment(zeros.data(), 5, 7, cold);
  CHECK(r.col_for_row == std::vector<int32_t>{0, 1, 2, 3, 4});
  CHECK(r.row_for_col == std::vector<int32_t>{0, 1, 2, 3, 4, -1, -1});
  // With the warm start on a square all-equal matrix: some permutation, the same every time.
  const std::vector<float> ones(6 * 6, 1.0f);
  const LsapResult a = linear_sum_assignment(ones.data(), 6, 6), b = linear_sum_assignment(ones.data(), 6, 6);
  CHECK(a.col_for_row == b.col_for_row);
  CHECK(a.total_cost == 6.0);
  check_certificate(ones, 6, 6, a);
}

TEST_CASE("lsap: tall matrices are solved transposed, free rows get -1") {
  // 3 rows compete for 1 column: the cheapest row wins.
  const float c[3] = {5.0f, 2.0f, 9.0f};
  const LsapResult r = linear_sum_assignment(c, 3, 1);
  CHECK(r.col_for_row == std::vector<int32_t>{-1, 0, -1});
  CHECK(r.row_for_col == std::vector<int32_t>{1});
  CHECK(r.total_cost == 2.0);
  CHECK(r.u[0] <= 0.0);
  CHECK(r.u[2] <= 0.0);
}

TEST_CASE("lsap: tensor input (strided view) equals the contiguous copy") {
  Rng rng(11);
  const std::vector<float> c = random_matrix(rng, 9, 12, 0);
  const Tensor t = Tensor::from({9, 12}, c.data());
  const Tensor tt = t.transpose_last2();  // [12, 9], not contiguous
  const LsapResult a = linear_sum_assignment(tt);
  const Tensor copy = tt.contiguous();
  const LsapResult b = linear_sum_assignment(copy.data(), 12, 9);
  CHECK(a.col_for_row == b.col_for_row);
  CHECK(a.total_cost == b.total_cost);
  CHECK_THROWS_AS(linear_sum_assignment(Tensor::zeros({4})), ShapeError);
}

TEST_CASE("lsap: the certificate checker rejects wrong answers") {
  const float c[9] = {1, 9, 9, 9, 1, 9, 9, 9, 1};  // unique optimum: the diagonal
  LsapResult r = linear_sum_assignment(c, 3, 3);
  CHECK(r.col_for_row == std::vector<int32_t>{0, 1, 2});
  CHECK(check_lsap_certificate(c, 3, 3, r).ok(kCertTol));
  LsapResult swapped = r;  // a valid but suboptimal assignment with the same potentials
  std::swap(swapped.col_for_row[0], swapped.col_for_row[1]);
  swapped.row_for_col = {1, 0, 2};
  swapped.total_cost = 9 + 9 + 1;
  CHECK_FALSE(check_lsap_certificate(c, 3, 3, swapped).ok(kCertTol));
  LsapResult infeasible = r;
  infeasible.u[0] += 100.0;
  CHECK_FALSE(check_lsap_certificate(c, 3, 3, infeasible).ok(kCertTol));
  LsapResult broken = r;
  broken.row_for_col[2] = 0;
  CHECK_FALSE(check_lsap_certificate(c, 3, 3, broken).valid_assignment);
}

TEST_CASE("lsap: empty and non-finite costs are rejected with row and column") {
  std::vector<float> c(4 * 6, 1.0f);
  CHECK_THROWS_AS(linear_sum_assignment(c.data(), 0, 6), std::invalid_argument);
  CHECK_THROWS_AS(linear_sum_assignment(c.data(), 4, 0), std::invalid_argument);
  const struct {
    float value;
    const char* name;
  } bad[] = {{NAN, "NaN"}, {INFINITY, "+Inf"}, {-INFINITY, "-Inf"}};
  for (const auto& b : bad) {
    for (const bool tall : {false, true}) {
      std::vector<float> x(c);
      x[2 * 6 + 5] = b.value;  // row 2, column 5 of a [4, 6] matrix
      try {
        // Viewed as [6, 4] when tall: element 17 is row 4, column 1.
        if (tall) linear_sum_assignment(x.data(), 6, 4);
        else linear_sum_assignment(x.data(), 4, 6);
        FAIL("expected std::invalid_argument");
      } catch (const std::invalid_argument& e) {
        const std::string msg = e.what();
        INFO(msg);
        CHECK(msg.find("linear_sum_assignment") != std::string::npos);
        CHECK(msg.find(b.name) != std::string::npos);
        CHECK(msg.find(tall ? "row 4, column 1" : "row 2, column 5") != std::string::npos);
      }
    }
  }
  CHECK_THROWS_AS(linear_sum_assignment_brute_force(c.data(), 11, 11), std::invalid_argument);
}

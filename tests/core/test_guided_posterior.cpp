// The guided posterior kernel (core/kernels/guided_posterior.h, MoReFlow Eq. 10) against the
// formula written out in double: p = (1 - g) p_null + g p_cond; a row with a negative entry is
// clipped at 0 and renormalised; a row that clips to all zeros is p_cond. Random rows are
// softmaxes of random logits (each sums to 1) over awkward widths, guidance inside and outside [0, 1].
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "core/kernels/guided_posterior.h"
#include "core/rng.h"
#include "tests/support/check.h"

using namespace mf;

namespace {

// softmax of normal(0, 2) logits, row by row: [rows, V]
std::vector<float> random_posterior(Rng& rng, int64_t rows, int64_t V) {
  std::vector<float> p(static_cast<size_t>(rows * V));
  for (int64_t r = 0; r < rows; ++r) {
    std::vector<double> z(static_cast<size_t>(V));
    double mx = -1e300, sum = 0;
    for (double& v : z) mx = std::max(mx, v = 2.0 * rng.normal());
    for (double& v : z) sum += (v = std::exp(v - mx));
    for (int64_t v = 0; v < V; ++v) p[r * V + v] = static_cast<float>(z[v] / sum);
  }
  return p;
}

// The formula in double (the clip decision on the double mixture).
std::vector<double> guided_reference(const std::vector<float>& n, const std::vector<float>& c, int64_t rows, int64_t V,
                                     double g) {
  std::vector<double> out(static_cast<size_t>(rows * V));
  for (int64_t r = 0; r < rows; ++r) {
    double* o = out.data() + r * V;
    bool negative = false;
    for (int64_t v = 0; v < V; ++v) negative |= (o[v] = (1 - g) * n[r * V + v] + g * c[r * V + v]) < 0;
    if (!negative) continue;
    double sum = 0;
    for (int64_t v = 0; v < V; ++v) sum += (o[v] = std::max(o[v], 0.0));
    for (int64_t v = 0; v < V; ++v) o[v] = sum > 0 ? o[v] / sum : c[r * V + v];
  }
  return out;
}

}  // namespace

TEST_CASE("guided posterior kernel: the direct formula on random posteriors, guidance in and outside [0, 1]") {
  Rng rng(11, 3);
  for (int64_t V : {1, 7, 16, 33, 513}) {
    const int64_t rows = 9;
    const std::vector<float> pn = random_posterior(rng, rows, V), pc = random_posterior(rng, rows, V);
    for (double g : {0.0, 0.5, 1.0, 2.0, 3.5, -1.0}) {
      INFO("V " << V << ", guidance " << g);
      std::vector<float> out(static_cast<size_t>(rows * V), -7.0f);
      guided_posterior_rows(out.data(), pn.data(), pc.data(), rows, V, g);
      const std::vector<double> ref = guided_reference(pn, pc, rows, V, g);
      std::vector<float> ref_f(ref.begin(), ref.end());
      // float mixing against double: a few ulp of the largest entry (|g| <= 3.5 scales the inputs)
      CHECK_ALLCLOSE_ARRAYS(out.data(), ref_f.data(), rows * V, 2e-6, 1e-5);
      for (int64_t r = 0; r < rows; ++r) {
        double sum = 0, mn = 1;
        for (int64_t v = 0; v < V; ++v) sum += out[r * V + v], mn = std::min<double>(mn, out[r * V + v]);
        CHECK(sum == doctest::Approx(1.0).epsilon(1e-5));
        CHECK(mn >= 0.0);
      }
    }
    // g = 0 and g = 1 select an input exactly (no clipping: both are distributions)
    std::vector<float> out(static_cast<size_t>(rows * V));
    guided_posterior_rows(out.data(), pn.data(), pc.data(), rows, V, 0.0);
    CHECK(std::memcmp(out.data(), pn.data(), out.size() * sizeof(float)) == 0);
    guided_posterior_rows(out.data(), pn.data(), pc.data(), rows, V, 1.0);
    CHECK(std::memcmp(out.data(), pc.data(), out.size() * sizeof(float)) == 0);
  }
}

TEST_CASE("guided posterior kernel: a row that clips to all zeros falls back to p_cond") {
  // g = 2: p = 2 p_cond - p_null; row 0 has p_cond = 0 -> p = -p_null <= 0 everywhere; row 1 clips
  // (0.1 * 2 - 0.3 < 0) and renormalises
  const float pn[] = {0.25f, 0.75f, 0.3f, 0.7f}, pc[] = {0.0f, 0.0f, 0.1f, 0.9f};
  float out[4];
  guided_posterior_rows(out, pn, pc, 2, 2, 2.0);
  CHECK(out[0] == 0.0f);
  CHECK(out[1] == 0.0f);
  CHECK(out[2] == 0.0f);
  CHECK(out[3] == 1.0f);
}

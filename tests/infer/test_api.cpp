// The C API over a tiny random model (tests/infer/tiny_model.h): queries, the per-error status
// codes (wrong layout, unknown condition, wrong frame size, wrong condition length, reverse
// missing), and that results do not depend on mmap, thread count or repetition and that the codes
// are in range.
#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "infer/moreflow.h"
#include "tests/infer/tiny_model.h"

namespace {

struct Model {
  std::string path;
  mf_retargeter* r = nullptr;
  explicit Model(const std::string& tag, mf::test::TinyModelOptions o = {}, int threads = 1, uint32_t flags = 0)
      : path(mf::test::tiny_model_path(tag)) {
    mf::test::write_tiny_model(path, o);
    REQUIRE(mf_retargeter_open(path.c_str(), threads, flags, &r) == MF_OK);
  }
  ~Model() {
    mf_retargeter_close(r);
    std::filesystem::remove(path);
  }
};

std::vector<float> run(mf_retargeter* r, const mf_retarget_options& o, const std::vector<float>& in, int32_t din,
                       int32_t dout, std::vector<int32_t>* codes = nullptr) {
  std::vector<float> out(size_t(32 * dout), -1.0f);
  std::vector<int32_t> ci(8), co(8);
  REQUIRE(mf_retarget_window(r, &o, in.data(), 32, din, out.data(), int64_t(out.size()), ci.data(), co.data()) == MF_OK);
  if (codes) *codes = co;
  return out;
}

}  // namespace

TEST_CASE("api: characters, layouts, window and conditions are reported") {
  Model m("query");
  const char* name = nullptr;
  CHECK(mf_retargeter_character(m.r, MF_SOURCE, &name) == MF_OK);
  CHECK(std::string(name) == "src");
  CHECK(mf_retargeter_character(m.r, MF_TARGET, &name) == MF_OK);
  CHECK(std::string(name) == "tgt");
  int32_t d = 0, w = 0, n = 0, has_rev = -1;
  double fps = 0;
  CHECK(mf_retargeter_feature_dim(m.r, MF_SOURCE, &d) == MF_OK);
  CHECK(d == 12);
  CHECK(mf_retargeter_channel_name(m.r, MF_TARGET, 3, &name) == MF_OK);
  CHECK(std::string(name) == "tgt.ch3");
  CHECK(mf_retargeter_channel_name(m.r, MF_TARGET, 10, &name) == MF_ERR_ARGUMENT);
  CHECK(mf_retargeter_window(m.r, &w, &fps) == MF_OK);
  CHECK(w == 32);
  CHECK(fps == 30.0);
  CHECK(mf_retargeter_has_reverse(m.r, &has_rev) == MF_OK);
  CHECK(has_rev == 1);
  CHECK(mf_retargeter_condition_count(m.r, &n) == MF_OK);
  CHECK(n == 2);
  CHECK(mf_retargeter_condition_name(m.r, 1, &name) == MF_OK);
  CHECK(std::string(name) == "root-vel-planar");
  CHECK(mf_retargeter_condition_dim(m.r, "root-vel-planar", MF_SOURCE, &d) == MF_OK);
  CHECK(d == 3);
  CHECK(mf_retargeter_condition_dim(m.r, "no-such", MF_SOURCE, &d) == MF_ERR_UNKNOWN_CONDITION);
}

TEST_CASE("api: wrong layout - unknown condition - wrong frame size each have their status") {
  Model m("errors");
  std::vector<std::string> names;
  for (int c = 0; c < 12; ++c) names.push_back("src.ch" + std::to_string(c));
  std::vector<const char*> p;
  for (auto& s : names) p.push_back(s.c_str());
  CHECK(mf_retargeter_check_layout(m.r, MF_SOURCE, p.data(), 12) == MF_OK);
  CHECK(mf_retargeter_check_layout(m.r, MF_SOURCE, p.data(), 11) == MF_ERR_LAYOUT);
  CHECK(std::strstr(mf_last_error(), "11 channels") != nullptr);
  names[4] = "src.chX";
  p[4] = names[4].c_str();
  CHECK(mf_retargeter_check_layout(m.r, MF_SOURCE, p.data(), 12) == MF_ERR_LAYOUT);
  CHECK(std::strstr(mf_last_error(), "src.chX") != nullptr);
  CHECK(mf_retargeter_check_layout(m.r, MF_TARGET, p.data(), 12) == MF_ERR_LAYOUT);

  const std::vector<float> in = mf::test::tiny_frames(12, 1);
  std::vector<float> out(32 * 10);
  mf_retarget_options o = mf_retarget_options_default();
  CHECK(mf_retarget_window(m.r, &o, in.data(), 32, 12, out.data(), 320, nullptr, nullptr) == MF_OK);
  CHECK(mf_retarget_window(m.r, &o, in.data(), 32, 11, out.data(), 320, nullptr, nullptr) == MF_ERR_FRAME_SIZE);
  CHECK(std::strstr(mf_last_error(), "11 floats") != nullptr);
  CHECK(mf_retarget_window(m.r, &o, in.data(), 31, 12, out.data(), 320, nullptr, nullptr) == MF_ERR_FRAME_SIZE);
  CHECK(mf_retarget_window(m.r, &o, in.data(), 32, 12, out.data(), 319, nullptr, nullptr) == MF_ERR_FRAME_SIZE);
  o.condition = "world-ee:left-hand";
  CHECK(mf_retarget_window(m.r, &o, in.data(), 32, 12, out.data(), 320, nullptr, nullptr) == MF_ERR_UNKNOWN_CONDITION);
  CHECK(std::strstr(mf_last_error(), "root-vel-planar") != nullptr);  // the message lists the model's names
  const float phi[3] = {1.0f, 0.0f, 0.2f};
  o.condition = "root-vel-planar";
  o.phi = phi;
  o.phi_dim = 2;
  CHECK(mf_retarget_window(m.r, &o, in.data(), 32, 12, out.data(), 320, nullptr, nullptr) == MF_ERR_FRAME_SIZE);
  o.phi_dim = 3;
  CHECK(mf_retarget_window(m.r, &o, in.data(), 32, 12, out.data(), 320, nullptr, nullptr) == MF_OK);
  o.steps = 0;
  CHECK(mf_retarget_window(m.r, &o, in.data(), 32, 12, out.data(), 320, nullptr, nullptr) == MF_ERR_ARGUMENT);
  CHECK(mf_retarget_window(nullptr, &o, in.data(), 32, 12, out.data(), 320, nullptr, nullptr) == MF_ERR_ARGUMENT);
}

TEST_CASE("api: reverse is refused for a forward-only file and works with both halves") {
  mf::test::TinyModelOptions fo;
  fo.reverse = false;
  Model fwd("fwd-only", fo);
  const std::vector<float> tin = mf::test::tiny_frames(10, 2);
  std::vector<float> out(32 * 12);
  mf_retarget_options o = mf_retarget_options_default();
  o.reverse = 1;
  CHECK(mf_retarget_window(fwd.r, &o, tin.data(), 32, 10, out.data(), 384, nullptr, nullptr) == MF_ERR_UNSUPPORTED);
  Model both("both");
  CHECK(mf_retarget_window(both.r, &o, tin.data(), 32, 10, out.data(), 384, nullptr, nullptr) == MF_OK);
}

TEST_CASE("api: results do not depend on mmap - threads - repetition") {
  Model a("same-a", {}, 1, 0), b("same-b", {}, 2, MF_OPEN_MMAP);
  const std::vector<float> in = mf::test::tiny_frames(12, 3);
  mf_retarget_options o = mf_retarget_options_default();
  std::vector<int32_t> ca, cb;
  const std::vector<float> ya = run(a.r, o, in, 12, 10, &ca), yb = run(b.r, o, in, 12, 10, &cb);
  CHECK(ya == yb);
  CHECK(ca == cb);
  CHECK(run(a.r, o, in, 12, 10) == ya);
  for (int32_t c : ca) CHECK((c >= 0 && c < 32));
  const float phi[3] = {2.0f, -1.0f, 0.5f};
  o.condition = "root-vel-planar";
  o.phi = phi;
  o.phi_dim = 3;
  o.guidance = 3.0f;
  const std::vector<float> yc = run(a.r, o, in, 12, 10);
  CHECK(run(b.r, o, in, 12, 10) == yc);
  std::vector<float> in2 = mf::test::tiny_frames(12, 4);
  CHECK(run(a.r, mf_retarget_options_default(), in2, 12, 10) != ya);  // the input matters
  (void)yc;
}

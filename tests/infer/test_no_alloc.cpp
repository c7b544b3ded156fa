// Fixed memory: after mf_retargeter_open, a retarget call (window or stream) makes no heap
// allocation. A counting hook on every global operator new of this test binary and, outside
// sanitizer builds, on malloc / calloc / realloc / aligned_alloc / memalign (forwarding to
// glibc's __libc_* entry points; the technique of tests/core/test_pool.cpp) sees every
// allocation of the library, OpenMP included. Checked at 1 and 2 threads, with the null
// condition and a guided condition (two posterior copies).
#include <doctest/doctest.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <new>
#include <vector>

#include "infer/moreflow.h"
#include "tests/infer/tiny_model.h"

#include "tests/support/allocation_counter.h"  // the counting hooks (g_heap_calls)

TEST_CASE("no allocation: retarget_window and the stream allocate nothing after open (1 and 2 threads)") {
  const std::string path = mf::test::tiny_model_path("noalloc");
  mf::test::write_tiny_model(path);
  const std::vector<float> in = mf::test::tiny_frames(12, 9, 100);
  std::vector<float> out(size_t(132 * 10));
  std::vector<int32_t> ci(8), co(8);
  const float phi[3] = {1.0f, 0.5f, -0.2f};
  for (int threads : {1, 2}) {
    CAPTURE(threads);
    mf_retargeter* r = nullptr;
    REQUIRE(mf_retargeter_open(path.c_str(), threads, 0, &r) == MF_OK);
    mf_retarget_options guided = mf_retarget_options_default();
    guided.condition = "root-vel-planar";
    guided.phi = phi;
    guided.phi_dim = 3;
    guided.guidance = 2.0f;
    mf_stream* s = nullptr;
    REQUIRE(mf_stream_create(r, &guided, 0, &s) == MF_OK);
    const uint64_t before = g_heap_calls.load();
    for (int rep = 0; rep < 3; ++rep) {
      CHECK(mf_retarget_window(r, nullptr, in.data(), 32, 12, out.data(), 320, ci.data(), co.data()) == MF_OK);
      CHECK(mf_retarget_window(r, &guided, in.data(), 32, 12, out.data(), 320, ci.data(), co.data()) == MF_OK);
      int32_t n = 0, total = 0;
      CHECK(mf_stream_push(s, in.data(), 100, 12, out.data(), 132, &n) == MF_OK);
      total += n;
      CHECK(mf_stream_flush(s, out.data() + total * 10, 132 - total, &n) == MF_OK);
      total += n;
      CHECK(total == 100);
      CHECK(mf_stream_reset(s) == MF_OK);
    }
    CHECK(mf_retarget_window(r, nullptr, in.data(), 32, 11, out.data(), 320, nullptr, nullptr) == MF_ERR_FRAME_SIZE);
    const uint64_t calls = g_heap_calls.load() - before;
    CHECK(calls == 0);
    mf_stream_destroy(s);
    mf_retargeter_close(r);
  }
  std::filesystem::remove(path);
}

TEST_CASE("no allocation: the counting hook sees allocations (the check above can fail)") {
  const uint64_t before = g_heap_calls.load();
  std::vector<int>* v = new std::vector<int>(100);
  CHECK(g_heap_calls.load() >= before + 2);
  delete v;
  const std::string path = mf::test::tiny_model_path("noalloc2");
  mf::test::write_tiny_model(path);
  const uint64_t before_open = g_heap_calls.load();
  mf_retargeter* r = nullptr;
  REQUIRE(mf_retargeter_open(path.c_str(), 1, 0, &r) == MF_OK);
  CHECK(g_heap_calls.load() > before_open);  // open allocates (the arena), the calls do not
  mf_retargeter_close(r);
  std::filesystem::remove(path);
}

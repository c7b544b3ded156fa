// BufferPool under concurrent first use (core/pool.h). Kept apart from test_pool.cpp, whose
// counting allocation hooks the ThreadSanitizer build leaves out (TSan's runtime defines
// operator new itself), so that this test runs under TSan too.
#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

#include "core/pool.h"

using namespace mf;

// Regression (issue: a data race in BufferPool::impl()): the pool's state was created lazily on
// the first acquire() without synchronisation, so threads that allocated first at the same moment
// each built their own free lists; one was leaked and requests were counted in different places.
// Here 8 threads wait on a spin barrier and then allocate first together, 100 times over fresh
// pools. Every request must be counted by the one state the pool has, and every block handed out
// at the same time must be distinct. (The ThreadSanitizer build of scripts/test also sees any race
// here directly.)
TEST_CASE("pool: first allocation from many threads at once sees one pool state") {
  constexpr int kThreads = 8, kRounds = 100, kPerThread = 16;
  for (int round = 0; round < kRounds; ++round) {
    BufferPool pool;
    std::atomic<int> arrived{0};
    std::vector<std::vector<void*>> blocks(kThreads);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        arrived.fetch_add(1);
        while (arrived.load() < kThreads) {
        }
        for (int i = 0; i < kPerThread; ++i) blocks[t].push_back(pool.acquire(256 + 64 * (i % 3)));
      });
    }
    for (auto& th : threads) th.join();
    const PoolStats s = pool.stats();
    REQUIRE(s.requests == uint64_t{kThreads} * kPerThread);
    REQUIRE(s.system_allocs == uint64_t{kThreads} * kPerThread);
    std::vector<void*> all;
    for (auto& b : blocks) all.insert(all.end(), b.begin(), b.end());
    std::sort(all.begin(), all.end());
    REQUIRE(std::adjacent_find(all.begin(), all.end()) == all.end());
    for (int t = 0; t < kThreads; ++t)
      for (int i = 0; i < kPerThread; ++i) pool.release(blocks[t][i], 256 + 64 * (i % 3));
    REQUIRE(pool.stats().bytes_in_use == 0);
  }
}

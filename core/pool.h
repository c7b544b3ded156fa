// The activation arena: a caching allocator for tensor buffers and autograd metadata.
//
// A training step allocates the same set of buffers every time. The pool rounds each request up
// to a size class (4 classes per power of two, so at most 25 % slack), keeps freed blocks on an
// intrusive free list per class and hands them out again, so once warm a step makes no system
// allocation (tests/core/test_pool.cpp checks this with the counters below and a malloc hook;
// warm means two steps: the first also creates the parameters' gradient buffers).
// Blocks are 64-byte aligned. Thread-safe (one mutex; blocks are requested per op, not per
// element, so contention is negligible).
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>

namespace mf {

struct PoolStats {
  uint64_t system_allocs = 0;   // blocks obtained from the system allocator, ever
  uint64_t requests = 0;        // acquire() calls, ever
  uint64_t bytes_reserved = 0;  // bytes held (in use + cached)
  uint64_t bytes_in_use = 0;
};

class BufferPool {
 public:
  // The process-wide pool every tensor uses.
  static BufferPool& instance();
  // A separate pool (tests; an isolated arena). Fully built here, so any number of threads may
  // call acquire() on it at once from its first use on.
  BufferPool();
  BufferPool(const BufferPool&) = delete;
  BufferPool& operator=(const BufferPool&) = delete;
  void* acquire(size_t bytes);
  void release(void* p, size_t bytes);
  PoolStats stats() const;
  // Returns all cached (free) blocks to the system.
  void trim();
  ~BufferPool();

 private:
  struct Impl;
  Impl* impl() const;
  Impl* const impl_;  // built by the constructor, never replaced
};

// std-style allocator over the pool, for allocate_shared of tensor metadata and graph nodes.
template <class T>
struct PoolAllocator {
  using value_type = T;
  PoolAllocator() = default;
  template <class U>
  PoolAllocator(const PoolAllocator<U>&) {}
  T* allocate(size_t n) { return static_cast<T*>(BufferPool::instance().acquire(n * sizeof(T))); }
  void deallocate(T* p, size_t n) { BufferPool::instance().release(p, n * sizeof(T)); }
  template <class U>
  bool operator==(const PoolAllocator<U>&) const { return true; }
  template <class U>
  bool operator!=(const PoolAllocator<U>&) const { return false; }
};

template <class T, class... Args>
std::shared_ptr<T> make_pooled(Args&&... args) {
  return std::allocate_shared<T>(PoolAllocator<T>(), std::forward<Args>(args)...);
}

}  // namespace mf

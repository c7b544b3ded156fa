// BufferPool implementation (see pool.h): size classes with intrusive free lists.
#include "core/pool.h"

#include <cstdlib>
#include <mutex>

namespace mf {

namespace {
constexpr size_t kAlign = 64;
constexpr int kNumClasses = 4 * 48;  // up to 2^48 bytes

// Size class index and its rounded size: 4 steps per power of two above 64 bytes.
int size_class(size_t bytes, size_t* rounded) {
  if (bytes <= kAlign) {
    *rounded = kAlign;
    return 0;
  }
  int log2 = 63 - __builtin_clzll(bytes - 1);  // 2^log2 < bytes <= 2^(log2+1)
  size_t base = size_t{1} << log2;
  size_t step = base / 4;
  size_t k = (bytes - base + step - 1) / step;  // 1..4
  *rounded = base + k * step;
  return (log2 - 5) * 4 + static_cast<int>(k) - 1;
}

struct FreeBlock {
  FreeBlock* next;
};
}  // namespace

struct BufferPool::Impl {
  std::mutex mutex;
  FreeBlock* free_lists[kNumClasses] = {};
  PoolStats stats;
};

BufferPool& BufferPool::instance() {
  static BufferPool* pool = new BufferPool();  // never destroyed: tensors may outlive statics
  return *pool;
}

// The Impl is built in the constructor, before instance() returns the pool to any thread (C++11
// guarantees a function-local static is initialised exactly once, even under concurrent first
// calls), so every thread sees the same free lists and mutex. It was once created lazily on first
// acquire() without synchronisation: two OpenMP threads allocating first each built one (a leak,
// and for a moment two free lists under two mutexes).
BufferPool::BufferPool() : impl_(new Impl()) {}

BufferPool::Impl* BufferPool::impl() const { return impl_; }

BufferPool::~BufferPool() {
  trim();
  delete impl_;
}

void* BufferPool::acquire(size_t bytes) {
  Impl* im = impl();
  size_t rounded;
  int cls = size_class(bytes == 0 ? 1 : bytes, &rounded);
  std::lock_guard<std::mutex> lock(im->mutex);
  im->stats.requests++;
  im->stats.bytes_in_use += rounded;
  if (FreeBlock* b = im->free_lists[cls]) {
    im->free_lists[cls] = b->next;
    return b;
  }
  // aligned_alloc needs a size that is a multiple of the alignment.
  void* p = std::aligned_alloc(kAlign, (rounded + kAlign - 1) & ~(kAlign - 1));
  if (!p) throw std::bad_alloc();
  im->stats.system_allocs++;
  im->stats.bytes_reserved += rounded;
  return p;
}

void BufferPool::release(void* p, size_t bytes) {
  if (!p) return;
  Impl* im = impl();
  size_t rounded;
  int cls = size_class(bytes == 0 ? 1 : bytes, &rounded);
  std::lock_guard<std::mutex> lock(im->mutex);
  im->stats.bytes_in_use -= rounded;
  auto* b = static_cast<FreeBlock*>(p);
  b->next = im->free_lists[cls];
  im->free_lists[cls] = b;
}

PoolStats BufferPool::stats() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->stats;
}

void BufferPool::trim() {
  Impl* im = impl();
  std::lock_guard<std::mutex> lock(im->mutex);
  for (int c = 0; c < kNumClasses; ++c) {
    size_t base = size_t{1} << (c / 4 + 5);
    size_t rounded = c < 4 ? kAlign : base + (c % 4 + 1) * (base / 4);
    while (FreeBlock* b = im->free_lists[c]) {
      im->free_lists[c] = b->next;
      std::free(b);
      im->stats.bytes_reserved -= rounded;
    }
  }
}

}  // namespace mf

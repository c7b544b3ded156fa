// The communicator interface's shared parts and the single-process implementation (see
// distributed.h).
#include "nn/distributed.h"

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>

namespace mf {

namespace {

// data = in_0 + in_1 + ... (rank order), from the gathered rows [ranks, n].
template <class T>
void sum_rows_in_rank_order(T* data, const T* rows, int ranks, int64_t n) {
  for (int64_t i = 0; i < n; ++i) data[i] = rows[i];
  for (int r = 1; r < ranks; ++r) {
    const T* row = rows + static_cast<int64_t>(r) * n;
    for (int64_t i = 0; i < n; ++i) data[i] += row[i];
  }
}

}  // namespace

// Every rank's data gathered as rows [size(), n] into the scratch buffer, then summed in rank order.
template <class T>
void Communicator::allreduce_sum_in_rank_order(T* data, int64_t n) {
  if (size() == 1 || n == 0) return;
  gather_scratch_.resize(static_cast<size_t>(size()) * n * sizeof(T));
  T* rows = reinterpret_cast<T*>(gather_scratch_.data());
  allgather_bytes(data, n * static_cast<int64_t>(sizeof(T)), rows);
  sum_rows_in_rank_order(data, rows, size(), n);
}

void Communicator::allreduce_sum(float* data, int64_t n) { allreduce_sum_in_rank_order(data, n); }
void Communicator::allreduce_sum(double* data, int64_t n) { allreduce_sum_in_rank_order(data, n); }

void LocalCommunicator::allgather_bytes(const void* in, int64_t bytes, void* out) {
  if (bytes > 0 && in != out) std::memmove(out, in, static_cast<size_t>(bytes));
}

// A two-phase rendezvous: ranks post their pointers (phase 0), all read, then all leave
// (phase 1) before the next collective may post again.
struct ThreadGroup::State {
  std::mutex mu;
  std::condition_variable cv;
  std::vector<const void*> posted;
  std::vector<int64_t> arrived_round;  // [ranks] the last round each rank posted in
  int64_t round = 0;                   // the collective in progress
  int left = 0;                        // ranks that have read in this round
  bool failed = false;
};

ThreadGroup::ThreadGroup(int ranks) : ranks_(ranks), state_(std::make_unique<State>()) {
  if (ranks < 1) throw std::invalid_argument("ThreadGroup: ranks must be >= 1");
  state_->posted.assign(ranks, nullptr);
  state_->arrived_round.assign(ranks, -1);
}

ThreadGroup::~ThreadGroup() = default;

void ThreadCommunicator::exchange(const void* ptr, const std::function<void(const std::vector<const void*>&)>& read) {
  ThreadGroup::State& st = group_.state();
  std::unique_lock<std::mutex> lock(st.mu);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
  const int64_t my_round = st.round;
  st.posted[rank_] = ptr;
  st.arrived_round[rank_] = my_round;
  auto fail = [&](int silent) {
    st.failed = true;
    st.cv.notify_all();
    throw std::runtime_error("rank " + std::to_string(rank_) + ": no reply from rank " + std::to_string(silent) +
                             " within " + std::to_string(timeout_seconds) + " s at step " + std::to_string(step_) +
                             "; stopping");
  };
  auto all_posted = [&] {
    for (int r = 0; r < group_.ranks(); ++r)
      if (st.arrived_round[r] != my_round) return false;
    return true;
  };
  st.cv.notify_all();
  while (!all_posted() && st.round == my_round) {
    if (st.failed || st.cv.wait_until(lock, deadline) == std::cv_status::timeout) {
      int silent = 0;
      while (silent < group_.ranks() && st.arrived_round[silent] == my_round) ++silent;
      fail(silent);
    }
  }
  read(st.posted);
  if (++st.left == group_.ranks()) {  // the last reader closes the round
    st.left = 0;
    ++st.round;
    st.cv.notify_all();
  } else {
    while (st.round == my_round) {
      if (st.failed || st.cv.wait_until(lock, deadline) == std::cv_status::timeout) fail(-1);
    }
  }
}

void ThreadCommunicator::allgather_bytes(const void* in, int64_t bytes, void* out) {
  bytes_contributed += bytes;
  std::vector<unsigned char> copy(static_cast<const unsigned char*>(in), static_cast<const unsigned char*>(in) + bytes);
  exchange(copy.data(), [&](const std::vector<const void*>& posted) {
    for (size_t r = 0; r < posted.size(); ++r)
      std::memcpy(static_cast<unsigned char*>(out) + r * bytes, posted[r], static_cast<size_t>(bytes));
  });
}

void ThreadCommunicator::broadcast_bytes(void* data, int64_t bytes, int root) {
  if (rank_ == root) bytes_contributed += bytes;
  std::vector<unsigned char> copy;
  if (rank_ == root) copy.assign(static_cast<unsigned char*>(data), static_cast<unsigned char*>(data) + bytes);
  exchange(copy.data(), [&](const std::vector<const void*>& posted) {
    if (rank_ != root) std::memcpy(data, posted[root], static_cast<size_t>(bytes));
  });
}

void ThreadCommunicator::barrier() {
  exchange(nullptr, [](const std::vector<const void*>&) {});
}

Communicator& local_communicator() {
  static LocalCommunicator comm;
  return comm;
}

void check_same_resume_step(Communicator& comm, int64_t step, const std::string& who, const std::string& run_path) {
  double st = static_cast<double>(step), st0 = st;
  comm.broadcast(&st0, 1, 0);
  if (st0 != st)
    throw std::runtime_error(who + ": rank " + std::to_string(comm.rank()) + " resumes at step " +
                             std::to_string(step) + " but rank 0 at step " + std::to_string(int64_t(st0)) +
                             " (every rank needs the same run directory " + run_path + ")");
}


int64_t DataParallelPlan::shard_rows(int64_t B, const std::string& what) const {
  if (ranks < 1 || accumulate < 1)
    throw std::invalid_argument(what + ": ranks (" + std::to_string(ranks) + ") and --accumulate (" +
                                std::to_string(accumulate) + ") must be >= 1");
  if (B % shards() != 0)
    throw std::invalid_argument(what + ": the batch of " + std::to_string(B) + " rows does not split into " +
                                std::to_string(ranks) + " ranks x " + std::to_string(accumulate) +
                                " micro-batches (expected a multiple of " + std::to_string(shards()) + ")");
  return B / shards();
}

GradientAccumulator::GradientAccumulator(std::vector<NamedTensor> params) : params_(std::move(params)) {
  for (const NamedTensor& p : params_) {
    offset_.push_back(numel_);
    numel_ += p.tensor.numel();
  }
  flat_.assign(static_cast<size_t>(numel_), 0.0f);
}

void GradientAccumulator::add_micro_batch(int64_t m) {
  for (size_t j = 0; j < params_.size(); ++j) {
    Tensor& p = params_[j].tensor;
    float* acc = flat_.data() + offset_[j];
    const int64_t n = p.numel();
    Tensor g = p.grad();
    if (!g.defined()) {
      if (m == 0) std::fill_n(acc, n, 0.0f);
      continue;
    }
    const float* gd = g.data();
    if (m == 0) {
      std::copy(gd, gd + n, acc);  // local = g_first
    } else {
      for (int64_t i = 0; i < n; ++i) acc[i] += gd[i];  // local += g_m
    }
    p.zero_grad();
  }
}

void GradientAccumulator::finish(Communicator& comm, int64_t shards) {
  comm.allreduce_sum(flat_.data(), numel_);
  const float div = static_cast<float>(shards);
  for (size_t j = 0; j < params_.size(); ++j) {
    Tensor g = params_[j].tensor.grad();
    if (!g.defined()) continue;  // no micro-batch reached it (the same on every rank)
    const float* acc = flat_.data() + offset_[j];
    float* gd = g.data();
    const int64_t n = g.numel();
    if (shards > 1) {
      for (int64_t i = 0; i < n; ++i) gd[i] = acc[i] / div;
    } else {
      std::copy(acc, acc + n, gd);
    }
  }
}

ShardRngStreams::ShardRngStreams(Module& module) : rngs_(module.named_rngs()), base_(rngs_.size(), 0) {}

void ShardRngStreams::begin_step() {
  for (size_t i = 0; i < rngs_.size(); ++i) base_[i] = rngs_[i].second->counter();
}

void ShardRngStreams::begin_shard(int64_t s) {
  for (size_t i = 0; i < rngs_.size(); ++i)
    rngs_[i].second->set_counter(base_[i] + static_cast<uint64_t>(s) * kShardCounterStride);
}

void ShardRngStreams::end_step(int64_t shards) { begin_shard(shards); }

}  // namespace mf

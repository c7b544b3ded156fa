// The communicator the trainers use for data-parallel training (issue #10), and its
// single-process implementation. The MPI implementation lives in dist/ (mf_dist, built only
// when MPI is found); the trainers see only this interface, so they build and run without MPI.
//
// Determinism: MPI_Allreduce may add the ranks' buffers in any order, so the sums here never use
// it. allreduce_sum gathers every rank's buffer (allgather) and adds them in rank order on every
// rank: out = ((in_0 + in_1) + in_2) + ...; a single process that accumulates N micro-batches
// adds them in the same order (GradientAccumulator), so N ranks and `--accumulate N` perform the
// same float operations and give bit-identical checkpoints.
//
// Failure: every collective of the MPI implementation has a deadline (timeout_seconds); a rank
// that stops answering makes the others throw/abort with "rank R: no reply from rank S within
// T s at step K; stopping" instead of hanging.
// Not here: MPI itself (dist/mpi_communicator.h), choosing rows of a batch (the trainers).
#pragma once
#include <cstdint>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "nn/module.h"

namespace mf {

class Communicator {
 public:
  virtual ~Communicator() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  // What the implementation is ("single process", "MPI (OpenMPI 4.1), 2 ranks").
  virtual std::string describe() const = 0;

  // --- the primitives an implementation provides (all ranks call them in the same order) ---
  // out [size() * bytes] = the ranks' `in` [bytes] in rank order.
  virtual void allgather_bytes(const void* in, int64_t bytes, void* out) = 0;
  // data [bytes] of rank `root` copied to every rank.
  virtual void broadcast_bytes(void* data, int64_t bytes, int root) = 0;
  // Returns when every rank has reached it (or fails after the timeout).
  virtual void barrier() = 0;

  // --- built on the primitives ---
  // In place: data[i] = sum over ranks r = 0, 1, ... of data_r[i], added in rank order.
  void allreduce_sum(float* data, int64_t n);
  void allreduce_sum(double* data, int64_t n);
  // Rows: every rank gives `n` elements; out [size() * n] in rank order.
  void allgather(const float* in, int64_t n, float* out) { allgather_bytes(in, n * 4, out); }
  void allgather(const int32_t* in, int64_t n, int32_t* out) { allgather_bytes(in, n * 4, out); }
  void broadcast(double* data, int64_t n, int root = 0) { broadcast_bytes(data, n * 8, root); }

  // The step the trainer is at (1-based), named in timeout messages.
  void set_step(int64_t step) { step_ = step; }
  int64_t step() const { return step_; }
  // Seconds a collective may wait for the other ranks before it gives up.
  double timeout_seconds = 120.0;
  // Bytes this rank handed to collectives so far (its contribution; the bench reports it).
  int64_t bytes_contributed = 0;
  bool is_root() const { return rank() == 0; }

 protected:
  int64_t step_ = 0;

 private:
  template <class T>
  void allreduce_sum_in_rank_order(T* data, int64_t n);
  std::vector<unsigned char> gather_scratch_;
};

// One process: rank 0 of 1; the collectives copy.
class LocalCommunicator final : public Communicator {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  std::string describe() const override { return "single process"; }
  void allgather_bytes(const void* in, int64_t bytes, void* out) override;
  void broadcast_bytes(void*, int64_t, int) override {}
  void barrier() override {}
};

// Ranks that are threads of one process (tests and the bench: exercises the data-parallel path
// without MPI). All ranks of a group must call the same collectives in the same order. A rank
// that does not arrive within timeout_seconds makes the waiting ones throw std::runtime_error
// "rank R: no reply from rank S within T s at step K; stopping".
class ThreadGroup {
 public:
  explicit ThreadGroup(int ranks);
  ~ThreadGroup();
  int ranks() const { return ranks_; }
  struct State;
  State& state() { return *state_; }

 private:
  int ranks_;
  std::unique_ptr<State> state_;
};

class ThreadCommunicator final : public Communicator {
 public:
  ThreadCommunicator(ThreadGroup& group, int rank) : group_(group), rank_(rank) {}
  int rank() const override { return rank_; }
  int size() const override { return group_.ranks(); }
  std::string describe() const override { return std::to_string(size()) + " thread ranks"; }
  void allgather_bytes(const void* in, int64_t bytes, void* out) override;
  void broadcast_bytes(void* data, int64_t bytes, int root) override;
  void barrier() override;

 private:
  // Every rank posts `ptr`, then reads the others' posts, then leaves together.
  void exchange(const void* ptr, const std::function<void(const std::vector<const void*>&)>& read);
  ThreadGroup& group_;
  int rank_;
};

// The process-wide single-process communicator (what trainers use when given none).
Communicator& local_communicator();

// A resumed data-parallel run: throws std::runtime_error unless every rank resumes at rank 0's
// `step`, i.e. found the same checkpoint (a shared or copied run directory `run_path`); `who`
// names the trainer in the message ("train_vq"). Collective: every rank calls it.
void check_same_resume_step(Communicator& comm, int64_t step, const std::string& who, const std::string& run_path);

// How a global batch of B rows is split: `shards` = ranks * accumulate micro-batches of
// B / shards rows each; rank r runs shards [r * accumulate, (r + 1) * accumulate).
struct DataParallelPlan {
  int ranks = 1, rank = 0;
  int64_t accumulate = 1;  // micro-batches per rank and step
  int64_t shards() const { return ranks * accumulate; }
  int64_t first_shard() const { return rank * accumulate; }
  // B / shards; throws std::invalid_argument naming `what` when B is not a multiple of shards().
  int64_t shard_rows(int64_t B, const std::string& what) const;
};

// Sums the gradients of the micro-batches of one step over shards, in a fixed order:
//   local = g_{first} + g_{first+1} + ...     (this rank's micro-batches, in order)
//   total = local_0 + local_1 + ...           (ranks in order, Communicator::allreduce_sum)
//   grad  = total / shards                    (skipped for one shard: then grad is untouched)
// With one rank and A micro-batches this is g_0 + ... + g_{A-1} in order; with A ranks of one
// micro-batch each it is the same sum, so both give bit-identical steps. Each parameter's
// gradient is copied into a flat buffer after its micro-batch's backward (not accumulated in
// the leaf), so the additions do not depend on how backward added the terms of one micro-batch.
class GradientAccumulator {
 public:
  explicit GradientAccumulator(std::vector<NamedTensor> params);
  // Call after micro-batch m's backward (m = 0, 1, ... on this rank); zeroes the leaves' grads.
  void add_micro_batch(int64_t m);
  // Reduces over ranks, divides by shards and writes the result into the leaves' grads.
  void finish(Communicator& comm, int64_t shards);
  int64_t numel() const { return numel_; }

 private:
  std::vector<NamedTensor> params_;
  std::vector<int64_t> offset_;  // [params] start of each parameter in flat_
  std::vector<float> flat_;      // [numel] this rank's sum of micro-batch gradients
  int64_t numel_ = 0;
};

// The module's random streams (dropout) for data-parallel shards. With more than one shard,
// shard s of a step draws from its streams restored at counter base + s * kShardCounterStride
// (base: the counter at the step's start), and after the step every stream sits at
// base + shards * kShardCounterStride; so shard s sees the same random numbers on any rank or
// as micro-batch s of an accumulating process. With one shard nothing is touched (the streams
// advance as before). A forward draws far fewer than 2^32 blocks.
class ShardRngStreams {
 public:
  static constexpr uint64_t kShardCounterStride = uint64_t{1} << 32;
  explicit ShardRngStreams(Module& module);
  void begin_step();           // remembers the counters
  void begin_shard(int64_t s); // positions every stream for shard s
  void end_step(int64_t shards);

 private:
  std::vector<std::pair<std::string, Rng*>> rngs_;
  std::vector<uint64_t> base_;
};

}  // namespace mf

// The MPI implementation of mf::Communicator (nn/distributed.h), for `mpirun -np N moreflow
// train-vq|train-flow ...`. Built only when CMake finds MPI (target mf_dist, which defines
// MF_HAVE_MPI for its users).
//
// Every collective is point-to-point non-blocking sends and receives (MPI_Isend / MPI_Irecv to
// and from every other rank) polled with MPI_Test against a deadline of timeout_seconds, so a
// rank that stops answering is named: "rank R: no reply from rank S within T s at step K;
// stopping", then MPI_Abort. The contents (rank-ordered rows) are what MPI_Allgather would give;
// the volume per rank is (N - 1) x its buffer out and in, as for a ring allgather.
//
// Test hook: MF_DIST_TEST_FAIL="RANK:STEP:MODE" makes rank RANK, at its first collective of step
// STEP (1-based), either exit(3) without finalising (MODE exit: a crashed rank) or stop answering
// (MODE hang: a stalled machine; it sleeps until killed). Used by the mpirun ctest entries.
#pragma once
#include <memory>
#include <string>

#include "nn/distributed.h"

namespace mf::dist {

// True when this process was started by an MPI launcher (OMPI_COMM_WORLD_SIZE, PMIX_RANK or
// PMI_SIZE in the environment).
bool launched_by_mpirun();

class MpiCommunicator final : public Communicator {
 public:
  // Initialises MPI (MPI_THREAD_FUNNELED: only the main thread calls MPI) unless it already is.
  explicit MpiCommunicator(double timeout_seconds = 120.0);
  ~MpiCommunicator() override;  // MPI_Finalize when this object initialised MPI
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  std::string describe() const override;
  void allgather_bytes(const void* in, int64_t bytes, void* out) override;
  void broadcast_bytes(void* data, int64_t bytes, int root) override;
  void barrier() override;
  // Ranks that share this machine (MPI_COMM_TYPE_SHARED), to split its cores among them.
  int ranks_on_this_node() const { return node_ranks_; }

 private:
  void maybe_fail_for_test();
  int next_tag();
  int rank_ = 0, size_ = 1, node_ranks_ = 1;
  bool owns_mpi_ = false;
  int tag_ = 0;
  int fail_rank_ = -1;
  int64_t fail_step_ = -1;
  std::string fail_mode_;
};

// An MpiCommunicator when launched by mpirun, else nullptr (the caller uses the local one).
std::unique_ptr<Communicator> make_world_communicator(double timeout_seconds);

}  // namespace mf::dist

// The communicator a training command (train-vq, train-flow) runs on: the MPI world when the
// program was built with MPI and started by mpirun, else this process alone. Under MPI without
// --threads, the machine's cores are split among the ranks on each node.
#pragma once
#include <algorithm>
#include <memory>

#include "core/parallel.h"
#include "nn/distributed.h"
#ifdef MF_HAVE_MPI
#include "dist/mpi_communicator.h"
#endif

namespace mf::cli {

struct TrainingCommunicator {
  std::unique_ptr<Communicator> world;  // null when single-process
  Communicator& get() { return world ? *world : local_communicator(); }
};

// `threads` is the command's --threads (<= 0: not given); `comm_timeout` its --comm-timeout.
inline TrainingCommunicator make_training_communicator(int threads, double comm_timeout) {
  TrainingCommunicator tc;
#ifdef MF_HAVE_MPI
  tc.world = dist::make_world_communicator(comm_timeout);
  if (tc.world && threads <= 0) {
    const int per_rank = std::max(1, num_threads() / static_cast<dist::MpiCommunicator&>(*tc.world).ranks_on_this_node());
    set_num_threads(per_rank);
  }
#else
  (void)threads;
  (void)comm_timeout;
#endif
  return tc;
}

}  // namespace mf::cli

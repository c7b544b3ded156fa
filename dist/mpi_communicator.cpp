// MPI communicator with deadlines (see mpi_communicator.h).
#include "dist/mpi_communicator.h"

// the C API only: OpenMPI's mpi.h pulls in its deprecated C++ bindings (libmpi_cxx) otherwise
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>

#include <chrono>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <thread>
#include <vector>

namespace mf::dist {

namespace {

void check_mpi(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return;
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, msg, &len);
  throw std::runtime_error(std::string("MPI: ") + what + " failed: " + std::string(msg, len));
}

// Polls the requests until all complete or the deadline passes. peer[i] is request i's rank.
// On timeout prints the message naming the first silent peer and aborts the job.
void wait_all(std::vector<MPI_Request>& req, const std::vector<int>& peer, const std::vector<bool>& is_recv, int me,
              double timeout_s, int64_t step) {
  using clock = std::chrono::steady_clock;
  const auto deadline = clock::now() + std::chrono::duration<double>(timeout_s);
  std::vector<bool> done(req.size(), false);
  size_t left = req.size();
  int spins = 0;
  while (left > 0) {
    for (size_t i = 0; i < req.size(); ++i) {
      if (done[i]) continue;
      int flag = 0;
      const int rc = MPI_Test(&req[i], &flag, MPI_STATUS_IGNORE);
      if (rc != MPI_SUCCESS) {
        std::fprintf(stderr, "rank %d: communication with rank %d failed at step %lld (is it still running?); stopping\n",
                     me, peer[i], static_cast<long long>(step));
        std::fflush(stderr);
        MPI_Abort(MPI_COMM_WORLD, 3);
      }
      if (flag) done[i] = true, --left;
    }
    if (left == 0) break;
    if (clock::now() > deadline) {
      int silent = -1;
      for (size_t i = 0; i < req.size() && silent < 0; ++i)
        if (!done[i] && is_recv[i]) silent = peer[i];
      for (size_t i = 0; i < req.size() && silent < 0; ++i)
        if (!done[i]) silent = peer[i];
      std::fprintf(stderr, "rank %d: no reply from rank %d within %g s at step %lld; stopping\n", me, silent, timeout_s,
                   static_cast<long long>(step));
      std::fflush(stderr);
      MPI_Abort(MPI_COMM_WORLD, 3);
    }
    // spin briefly for fast replies, then sleep so a waiting rank leaves the core to others
    if (++spins > 200) std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
}

}  // namespace

bool launched_by_mpirun() {
  return std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMIX_RANK") || std::getenv("PMI_SIZE");
}

MpiCommunicator::MpiCommunicator(double timeout) {
  timeout_seconds = timeout;
  int initialised = 0;
  MPI_Initialized(&initialised);
  if (!initialised) {
    int provided = 0;
    check_mpi(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    owns_mpi_ = true;
  }
  // errors come back to wait_all, which names the peer, instead of aborting inside MPI
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
  MPI_Comm node;
  if (MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node) == MPI_SUCCESS) {
    MPI_Comm_size(node, &node_ranks_);
    MPI_Comm_free(&node);
  }
  if (const char* f = std::getenv("MF_DIST_TEST_FAIL"); f && *f) {
    int r = -1;
    long long s = -1;
    char mode[16] = {0};
    if (std::sscanf(f, "%d:%lld:%15s", &r, &s, mode) != 3)
      throw std::invalid_argument(std::string("MF_DIST_TEST_FAIL='") + f + "': expected RANK:STEP:exit|hang");
    fail_rank_ = r;
    fail_step_ = s;
    fail_mode_ = mode;
  }
}

MpiCommunicator::~MpiCommunicator() {
  if (owns_mpi_) {
    int finalised = 0;
    MPI_Finalized(&finalised);
    if (!finalised) MPI_Finalize();
  }
}

std::string MpiCommunicator::describe() const {
  char version[MPI_MAX_LIBRARY_VERSION_STRING];
  int len = 0;
  MPI_Get_library_version(version, &len);
  std::string v(version, len);
  if (auto nl = v.find_first_of(",\n"); nl != std::string::npos) v.resize(nl);
  return "MPI (" + v + "), " + std::to_string(size_) + " ranks";
}

void MpiCommunicator::maybe_fail_for_test() {
  if (fail_rank_ != rank_ || step_ < fail_step_) return;
  std::fprintf(stderr, "rank %d: MF_DIST_TEST_FAIL: %s at step %lld\n", rank_, fail_mode_.c_str(),
               static_cast<long long>(step_));
  std::fflush(stderr);
  if (fail_mode_ == "hang") {
    std::this_thread::sleep_for(std::chrono::duration<double>(10 * timeout_seconds + 10));
  }
  std::_Exit(3);
}

int MpiCommunicator::next_tag() {
  tag_ = (tag_ + 1) % 32000;  // MPI guarantees tags up to 32767
  return tag_;
}

void MpiCommunicator::allgather_bytes(const void* in, int64_t bytes, void* out) {
  maybe_fail_for_test();
  if (bytes > INT_MAX) throw std::invalid_argument("MpiCommunicator::allgather_bytes: buffer over 2 GiB");
  bytes_contributed += bytes;
  const int tag = next_tag(), n = static_cast<int>(bytes);
  unsigned char* o = static_cast<unsigned char*>(out);
  if (o + int64_t(rank_) * bytes != in) std::memmove(o + int64_t(rank_) * bytes, in, static_cast<size_t>(bytes));
  if (size_ == 1) return;
  std::vector<MPI_Request> req;
  std::vector<int> peer;
  std::vector<bool> is_recv;
  for (const bool recv : {true, false}) {  // every receive posted before the first send
    for (int r = 0; r < size_; ++r) {
      if (r == rank_) continue;
      req.emplace_back();
      if (recv)
        check_mpi(MPI_Irecv(o + int64_t(r) * bytes, n, MPI_BYTE, r, tag, MPI_COMM_WORLD, &req.back()), "MPI_Irecv");
      else
        check_mpi(MPI_Isend(o + int64_t(rank_) * bytes, n, MPI_BYTE, r, tag, MPI_COMM_WORLD, &req.back()), "MPI_Isend");
      peer.push_back(r);
      is_recv.push_back(recv);
    }
  }
  wait_all(req, peer, is_recv, rank_, timeout_seconds, step_);
}

void MpiCommunicator::broadcast_bytes(void* data, int64_t bytes, int root) {
  maybe_fail_for_test();
  if (bytes > INT_MAX) throw std::invalid_argument("MpiCommunicator::broadcast_bytes: buffer over 2 GiB");
  if (root < 0 || root >= size_) throw std::invalid_argument("MpiCommunicator::broadcast_bytes: no rank " + std::to_string(root));
  const int tag = next_tag(), n = static_cast<int>(bytes);
  if (size_ == 1) return;
  std::vector<MPI_Request> req;
  std::vector<int> peer;
  std::vector<bool> is_recv;
  if (rank_ == root) {
    bytes_contributed += bytes;
    for (int r = 0; r < size_; ++r) {
      if (r == rank_) continue;
      req.emplace_back();
      check_mpi(MPI_Isend(data, n, MPI_BYTE, r, tag, MPI_COMM_WORLD, &req.back()), "MPI_Isend");
      peer.push_back(r);
      is_recv.push_back(false);
    }
  } else {
    req.emplace_back();
    check_mpi(MPI_Irecv(data, n, MPI_BYTE, root, tag, MPI_COMM_WORLD, &req.back()), "MPI_Irecv");
    peer.push_back(root);
    is_recv.push_back(true);
  }
  wait_all(req, peer, is_recv, rank_, timeout_seconds, step_);
}

void MpiCommunicator::barrier() {
  std::vector<unsigned char> out(static_cast<size_t>(size_));
  const unsigned char one = 1;
  allgather_bytes(&one, 1, out.data());
}

std::unique_ptr<Communicator> make_world_communicator(double timeout_seconds) {
  if (!launched_by_mpirun()) return nullptr;
  return std::make_unique<MpiCommunicator>(timeout_seconds);
}

}  // namespace mf::dist

// mf_dist without a launcher: outside mpirun the CLI must run single-process, so the world
// communicator is absent; the data-parallel plan's shard arithmetic and errors. The MPI runs
// themselves (2 ranks on loopback) are the "dist: mpirun ..." ctest entries, which run
// tests/dist/run_mpi_checks.sh on the built moreflow binary.
#include <doctest/doctest.h>

#include <cstdlib>
#include <stdexcept>

#include "dist/mpi_communicator.h"
#include "nn/distributed.h"

using namespace mf;

TEST_CASE("without an MPI launcher the world communicator is absent and the local one is rank 0 of 1") {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE"}) ::unsetenv(v);
  CHECK_FALSE(dist::launched_by_mpirun());
  CHECK(dist::make_world_communicator(5.0) == nullptr);
  Communicator& c = local_communicator();
  CHECK(c.rank() == 0);
  CHECK(c.size() == 1);
  double v[2] = {1.5, -2.0};
  c.allreduce_sum(v, 2);
  CHECK(v[0] == 1.5);
  CHECK(v[1] == -2.0);
  ::setenv("OMPI_COMM_WORLD_SIZE", "2", 1);
  CHECK(dist::launched_by_mpirun());
  ::unsetenv("OMPI_COMM_WORLD_SIZE");
}

TEST_CASE("DataParallelPlan: shards are ranks x micro-batches and rank r starts at shard r x accumulate") {
  DataParallelPlan p;
  p.ranks = 4;
  p.rank = 3;
  p.accumulate = 2;
  CHECK(p.shards() == 8);
  CHECK(p.first_shard() == 6);
  CHECK(p.shard_rows(64, "t") == 8);
  CHECK_THROWS_WITH_AS(p.shard_rows(60, "train_x"), doctest::Contains("train_x: the batch of 60 rows does not split"),
                       std::invalid_argument);
  p.accumulate = 0;
  CHECK_THROWS_AS(p.shard_rows(64, "t"), std::invalid_argument);
}

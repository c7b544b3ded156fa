// Run-time kernel-set selection (core/kernels/isa.h): the best set the CPU has, or the lower
// one MOREFLOW_ISA asks for. The variable is read once at start-up, so the override is tested
// in child processes: this test binary re-executed with MOREFLOW_ISA set, running only the
// "isa: the active kernel set ..." case, which checks against MF_TEST_EXPECT_ISA.
#include <doctest/doctest.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/kernels/isa.h"

extern char** environ;

namespace {

// Runs this binary on the one test case below with MOREFLOW_ISA=isa_env (unset when null)
// and MF_TEST_EXPECT_ISA=expected; returns its exit status (0: the child's checks passed).
int run_child(const char* isa_env, const char* expected) {
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "MOREFLOW_ISA=", 13) != 0 && std::strncmp(*e, "MF_TEST_EXPECT_ISA=", 19) != 0)
      env_strings.emplace_back(*e);
  if (isa_env) env_strings.push_back(std::string("MOREFLOW_ISA=") + isa_env);
  env_strings.push_back(std::string("MF_TEST_EXPECT_ISA=") + expected);
  std::vector<char*> envp;
  for (auto& s : env_strings) envp.push_back(s.data());
  envp.push_back(nullptr);
  std::string filter = "--test-case=isa: the active kernel set*";
  std::string quiet = "--no-version";
  std::string self = "/proc/self/exe";
  std::vector<char*> argv = {self.data(), filter.data(), quiet.data(), nullptr};
  // The child's report is not needed (its exit status is): keep the parent's log clean.
  posix_spawn_file_actions_t quiet_io;
  posix_spawn_file_actions_init(&quiet_io);
  posix_spawn_file_actions_addopen(&quiet_io, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&quiet_io, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid;
  const int rc = posix_spawn(&pid, "/proc/self/exe", &quiet_io, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&quiet_io);
  if (rc != 0) return -1;
  int status = 0;
  if (waitpid(pid, &status, 0) < 0 || !WIFEXITED(status)) return -1;
  return WEXITSTATUS(status);
}

}  // namespace

TEST_CASE("isa: the active kernel set is MF_TEST_EXPECT_ISA when given, else the CPU's best") {
  const char* expected = std::getenv("MF_TEST_EXPECT_ISA");
  if (expected != nullptr) {
    CHECK(std::string(mf::isa_name(mf::active_isa())) == expected);
  } else if (std::getenv("MOREFLOW_ISA") == nullptr) {
    CHECK(mf::active_isa() == mf::cpu_max_isa());
  } else {
    MESSAGE("MOREFLOW_ISA is set for this run: active set ", mf::isa_name(mf::active_isa()));
  }
}

TEST_CASE("isa: MOREFLOW_ISA selects each available set, a bad or too-high value falls back to the best") {
  const char* best = mf::isa_name(mf::cpu_max_isa());
  for (mf::Isa isa : mf::available_isas()) {
    INFO("MOREFLOW_ISA=", mf::isa_name(isa));
    CHECK(run_child(mf::isa_name(isa), mf::isa_name(isa)) == 0);
  }
  CHECK(run_child(nullptr, best) == 0);
  CHECK(run_child("", best) == 0);
  CHECK(run_child("sse9", best) == 0);  // unknown name: a warning, then the best set
  if (mf::cpu_max_isa() != mf::Isa::Avx512) CHECK(run_child("avx512", best) == 0);
  // The self-check can fail: expecting a set that is not the one selected.
  if (mf::cpu_max_isa() != mf::Isa::Scalar) CHECK(run_child("scalar", best) != 0);
}

TEST_CASE("isa: parse_isa and isa_name round-trip, unknown names throw naming the accepted values") {
  for (mf::Isa isa : {mf::Isa::Scalar, mf::Isa::Avx2, mf::Isa::Avx512})
    CHECK(mf::parse_isa(mf::isa_name(isa)) == isa);
  try {
    mf::parse_isa("avx9");
    FAIL("parse_isa accepted avx9");
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    CHECK(m.find("avx9") != std::string::npos);
    CHECK(m.find("scalar, avx2 or avx512") != std::string::npos);
  }
  CHECK(mf::available_isas().front() == mf::Isa::Scalar);
  CHECK(mf::available_isas().back() == mf::cpu_max_isa());
}

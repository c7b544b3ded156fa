// Output faults of a training run (issue #18), shared by the tokenizer and flow suites: a run in
// a forked child whose output can no longer be written once it has saved a first checkpoint,
// either because the disk is full (RLIMIT_FSIZE lowered below a checkpoint's size, SIGXFSZ
// ignored, so the next checkpoint's write(2) fails with EFBIG) or because its checkpoint folder
// has become read-only (chmod 0555; a child running as root first drops to uid/gid 65534 with
// setresgid/setresuid, since root ignores permission bits, on a scratch folder chowned to 65534).
// The fault is applied from nn/checkpoint.h's write hook, right after the first save's last file
// is renamed into place, and the child copies that checkpoint first: the "last good" bytes. The
// child reports the exception that stopped it through a pipe and exits 1, as the CLI does.
// Training happens only in children, as in real_kill.h.
#pragma once
#include <doctest/doctest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>

#include "nn/checkpoint.h"
#include "tests/support/real_kill.h"
#include "tests/support/temp_dir.h"

namespace mf::test {

enum class OutputFault { DiskFull, ReadOnlyFolder };

struct OutputFaultResult {
  bool ran = false;          // false: the fault could not be set up (skip_reason says why)
  std::string skip_reason;
  int exit_code = -1;        // the child's exit status (-1: killed by a signal)
  std::string message;       // what() of the exception that stopped the run ("" if none)
};

namespace detail {

struct OutputFaultPlan {
  OutputFault fault = OutputFault::DiskFull;
  int renames_before_fault = 0;  // checkpoint files committed before the fault
  std::string latest, good_copy, folder;
  rlim_t file_size_limit = 0;
  int renames = 0;
};
inline OutputFaultPlan g_output_fault;

inline void copy_file_or_exit(const std::string& from, const std::string& to) {
  std::error_code ec;
  std::filesystem::copy_file(from, to, std::filesystem::copy_options::overwrite_existing, ec);
  if (ec) _exit(4);
}

// nn/checkpoint.h's write hook in the child: counts renames, then keeps the last good
// checkpoint and breaks the output.
inline void output_fault_hook(const char* stage) {
  OutputFaultPlan& p = g_output_fault;
  if (std::strcmp(stage, "renamed") != 0 || ++p.renames != p.renames_before_fault) return;
  copy_file_or_exit(p.latest, p.good_copy);
  if (p.fault == OutputFault::DiskFull) {
    ::signal(SIGXFSZ, SIG_IGN);
    const rlimit lim{p.file_size_limit, p.file_size_limit};
    if (::setrlimit(RLIMIT_FSIZE, &lim) != 0) _exit(5);
  } else if (::chmod(p.folder.c_str(), 0555) != 0) {
    _exit(5);
  }
}

inline void write_all(int fd, const std::string& s) {
  size_t done = 0;
  while (done < s.size()) {
    const ssize_t w = ::write(fd, s.data() + done, s.size() - done);
    if (w <= 0) return;
    done += static_cast<size_t>(w);
  }
}

}  // namespace detail

// Runs `train(run_dir)` (a fresh run that saves at least two checkpoints) in a child with
// `fault` applied after `renames_before_fault` checkpoint files are in place (the first save:
// 2 files, the step's and latest). `latest`: the run's latest checkpoint (below run_dir);
// `good_copy`: where the child copies it before the fault (outside the checkpoint folder);
// `file_size_limit`: RLIMIT_FSIZE in bytes for DiskFull (below a checkpoint's size, above every
// other file the run appends to). The folder made read-only is latest's.
inline OutputFaultResult run_with_output_fault(const std::function<void(const std::string&)>& train,
                                               const std::string& scratch, const std::string& run_dir,
                                               const std::string& latest, const std::string& good_copy,
                                               OutputFault fault, int renames_before_fault,
                                               rlim_t file_size_limit = 0) {
  namespace fs = std::filesystem;
  OutputFaultResult res;
  const bool drop_root = fault == OutputFault::ReadOnlyFolder && ::geteuid() == 0;
  if (drop_root) {  // a folder the unprivileged child can write until the fault
    fs::create_directories(run_dir);
    for (const auto& e : fs::recursive_directory_iterator(scratch))
      if (::chown(e.path().c_str(), 65534, 65534) != 0) res.skip_reason = "chown to 65534 failed";
    if (::chown(scratch.c_str(), 65534, 65534) != 0) res.skip_reason = "chown to 65534 failed";
    if (!res.skip_reason.empty()) return res;
  }
  int fds[2];
  REQUIRE(::pipe(fds) == 0);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    ::close(fds[0]);
    if (drop_root && (::setresgid(65534, 65534, 65534) != 0 || ::setresuid(65534, 65534, 65534) != 0)) {
      detail::write_all(fds[1], std::string("setresuid(65534) failed: ") + std::strerror(errno));
      _exit(77);
    }
    detail::g_output_fault = {fault, renames_before_fault, latest, good_copy, fs::path(latest).parent_path().string(),
                              file_size_limit, 0};
    set_checkpoint_write_hook_for_testing(&detail::output_fault_hook);
    try {
      train(run_dir);
    } catch (const std::exception& e) {
      detail::write_all(fds[1], e.what());
      _exit(1);
    } catch (...) {
      _exit(3);
    }
    _exit(0);
  }
  ::close(fds[1]);
  char buf[4096];
  ssize_t n;
  while ((n = ::read(fds[0], buf, sizeof buf)) > 0 || (n < 0 && errno == EINTR))
    if (n > 0) res.message.append(buf, static_cast<size_t>(n));
  ::close(fds[0]);
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  res.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (res.exit_code == 77) {
    res.skip_reason = res.message;
    return res;
  }
  res.ran = true;
  if (fault == OutputFault::ReadOnlyFolder) ::chmod(fs::path(latest).parent_path().c_str(), 0755);  // so it can be removed
  return res;
}

// What every output-fault test asserts: the run stopped (exit 1) with an error naming the file
// it could not write and the reason, the latest checkpoint is the last good one byte for byte
// and loads (checksums verified), and no temporary file is left beside it.
inline void check_output_fault(const OutputFaultResult& r, const std::string& latest, const std::string& good_copy,
                               const std::string& reason) {
  namespace fs = std::filesystem;
  MESSAGE("the run stopped with: " << r.message);
  CHECK(r.exit_code == 1);
  CHECK(r.message.find(fs::path(latest).parent_path().string() + "/") != std::string::npos);  // names the file
  CHECK(r.message.find(".mfckpt") != std::string::npos);
  CHECK(r.message.find(reason) != std::string::npos);
  const std::string good = detail::file_bytes(good_copy);
  REQUIRE(!good.empty());
  CHECK(detail::file_bytes(latest) == good);
  CHECK_NOTHROW(load_checkpoint(latest));
  for (const auto& e : fs::directory_iterator(fs::path(latest).parent_path()))
    CHECK_MESSAGE(e.path().filename().string().find(".tmp.") == std::string::npos, "left behind: " << e.path());
}

// The two scenarios both suites run on a training run `train(run_dir)` of 6 steps with a
// checkpoint every 2 (scratch folders named by temp_prefix): the disk fills up after the first
// checkpoint (files capped at file_size_limit, above log.csv, below a checkpoint's size), or the
// checkpoint folder becomes read-only then (skipped with a message where this process cannot make
// one so). Either way the run must stop naming the checkpoint and leave step 2's intact.
inline void check_disk_full_run(const std::function<void(const std::string&)>& train, const std::string& temp_prefix,
                                rlim_t file_size_limit) {
  ScopedTempDir dir(temp_prefix, "full");
  const std::string run = dir.file("run"), latest = run + "/checkpoints/latest.mfckpt", good = dir.file("good.mfckpt");
  const OutputFaultResult r = run_with_output_fault(train, dir.path.string(), run, latest, good, OutputFault::DiskFull,
                                                    /*renames_before_fault=*/2, file_size_limit);
  REQUIRE(r.ran);
  check_output_fault(r, latest, good, "File too large");
  CHECK(std::filesystem::file_size(good) > file_size_limit);  // the limit was below a checkpoint's size
  CHECK(load_checkpoint(latest).step == 2);
}
inline void check_read_only_run(const std::function<void(const std::string&)>& train, const std::string& temp_prefix) {
  ScopedTempDir dir(temp_prefix, "ro");
  const std::string run = dir.file("run"), latest = run + "/checkpoints/latest.mfckpt", good = dir.file("good.mfckpt");
  const OutputFaultResult r =
      run_with_output_fault(train, dir.path.string(), run, latest, good, OutputFault::ReadOnlyFolder, 2);
  if (!r.ran) {
    MESSAGE("skipped: no way to make a folder read-only for this process (" << r.skip_reason << ")");
    return;
  }
  check_output_fault(r, latest, good, "Permission denied");
  CHECK(load_checkpoint(latest).step == 2);
}

}  // namespace mf::test

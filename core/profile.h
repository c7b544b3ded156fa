// Opt-in wall-clock accounting of a training step's phases and autograd ops, for
// `moreflow-bench flow-train --phases` and `vq-train --phases` (docs/training.md has the tables).
//
// Off by default: every hook is one load of a global flag. enable(true) (also a reset) makes the
// calling thread the profiled one; hooks called on other threads (OpenMP workers) are ignored,
// so only the trainer's own thread is timed and the counts need no synchronisation.
//   phases  Scope s("name"): the wall time between construction and destruction, summed per
//           name, with the GEMM work counted meanwhile (2 M N K per sgemm call: linear layers,
//           matmuls and convolutions, whose im2col products go through sgemm). Scopes may nest;
//           an outer one includes its inner ones.
//   ops     forward: the time from the previous recorded op (or forward_start()) to an op's
//           attach_grad_fn call is charged to "fwd <op>" — the op's own work plus any glue
//           since the previous op, so call forward_start() where a forward pass begins;
//           backward: each node's run_backward is charged to "bwd <op>". GEMM work is
//           charged the same way.
// Not for timing assertions: the machine is shared (bench/ reports medians and ratios).
#pragma once
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace mf::prof {

extern bool g_enabled;
inline bool enabled() { return g_enabled; }

void enable(bool on);  // on: resets the counts and makes this thread the profiled one
void reset();

void add_gemm_flops(int64_t flops);  // sgemm's hook
void forward_start();                // a forward pass begins: restart the op interval
void forward_op(const char* op);     // attach_grad_fn's hook

struct Entry {
  std::string name;
  double ms = 0;       // wall time summed
  double flops = 0;    // GEMM flops counted inside
  int64_t calls = 0;
};
std::vector<Entry> phases();  // in first-seen order
std::vector<Entry> ops();     // in first-seen order

// A timed region: a phase (summed under `name`) or, with Kind::BackwardOp, one autograd node's
// run_backward (summed under "bwd <name>"; the next forward op's interval starts after it).
class Scope {
 public:
  enum class Kind { Phase, BackwardOp };
  explicit Scope(const char* name, Kind kind = Kind::Phase);
  ~Scope();
  Scope(const Scope&) = delete;
  Scope& operator=(const Scope&) = delete;

 private:
  const char* name_;
  Kind kind_;
  bool on_;
  double flops0_ = 0;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace mf::prof

// Phase and op accounting (see profile.h).
#include "core/profile.h"

#include <thread>

namespace mf::prof {

bool g_enabled = false;

namespace {

std::thread::id g_thread;
double g_flops = 0;  // GEMM flops counted since enable()
std::chrono::steady_clock::time_point g_last_op;
double g_last_op_flops = 0;
std::vector<Entry> g_phases, g_ops;

bool on_this_thread() { return g_enabled && std::this_thread::get_id() == g_thread; }

Entry& find(std::vector<Entry>& list, const std::string& name) {
  for (Entry& e : list)
    if (e.name == name) return e;
  list.push_back(Entry{name});
  return list.back();
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

void enable(bool on) {
  reset();
  g_thread = std::this_thread::get_id();
  g_enabled = on;
}

void reset() {
  g_flops = 0;
  g_last_op_flops = 0;
  g_last_op = std::chrono::steady_clock::now();
  g_phases.clear();
  g_ops.clear();
}

void add_gemm_flops(int64_t flops) {
  if (on_this_thread()) g_flops += double(flops);
}

void forward_start() {
  if (!on_this_thread()) return;
  g_last_op = std::chrono::steady_clock::now();
  g_last_op_flops = g_flops;
}

void forward_op(const char* op) {
  if (!on_this_thread()) return;
  const auto now = std::chrono::steady_clock::now();
  Entry& e = find(g_ops, std::string("fwd ") + op);
  e.ms += std::chrono::duration<double, std::milli>(now - g_last_op).count();
  e.flops += g_flops - g_last_op_flops;
  ++e.calls;
  g_last_op = now;
  g_last_op_flops = g_flops;
}

std::vector<Entry> phases() { return g_phases; }
std::vector<Entry> ops() { return g_ops; }

Scope::Scope(const char* name, Kind kind) : name_(name), kind_(kind), on_(on_this_thread()) {
  if (!on_) return;
  flops0_ = g_flops;
  t0_ = std::chrono::steady_clock::now();
}

Scope::~Scope() {
  if (!on_ || !g_enabled) return;
  const bool op = kind_ == Kind::BackwardOp;
  Entry& e = op ? find(g_ops, std::string("bwd ") + name_) : find(g_phases, name_);
  e.ms += ms_since(t0_);
  e.flops += g_flops - flops0_;
  ++e.calls;
  if (op) {  // the next forward op's interval starts after this backward work
    g_last_op = std::chrono::steady_clock::now();
    g_last_op_flops = g_flops;
  }
}

}  // namespace mf::prof

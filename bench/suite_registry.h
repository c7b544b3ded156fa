// Benchmark suites of `moreflow-bench` register here (one file per suite, bench/suite_*.cpp):
//   static int run_gemm(const mf::bench::Args& a) { ... }  MF_REGISTER_SUITE("gemm", run_gemm);
// Suites print one JSON object per line when --json is given, else a readable table.
#pragma once
#include <string>
#include <vector>

namespace mf::bench {

struct Args {
  bool json = false;
  int repeats = 7;
  std::vector<int> threads = {1, 2};
  std::vector<std::string> rest;  // suite-specific arguments (e.g. --config cpu)
  // Value of "--name VALUE" in rest, or fallback.
  std::string get(const std::string& name, const std::string& fallback) const {
    for (size_t i = 0; i + 1 < rest.size(); ++i)
      if (rest[i] == name) return rest[i + 1];
    return fallback;
  }
};

using SuiteFn = int (*)(const Args&);
struct Suite {
  const char* name;
  const char* help;
  SuiteFn fn;
};
std::vector<Suite>& suite_registry();
struct SuiteRegistration {
  SuiteRegistration(const char* name, const char* help, SuiteFn fn) { suite_registry().push_back({name, help, fn}); }
};

}  // namespace mf::bench

#define MF_REGISTER_SUITE(name, help, fn) static ::mf::bench::SuiteRegistration mf_suite_reg_##fn{name, help, fn}

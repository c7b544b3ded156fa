// The `moreflow` program: global options (--version, --threads) and the registered subcommands.
#include <cstdio>
#include <exception>
#include <string>

#include "cli/command_registry.h"
#include "core/kernels/gemm.h"
#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/version.h"

namespace mf::cli {
std::vector<CommandAdder>& command_registry() {
  static std::vector<CommandAdder> registry;
  return registry;
}
}  // namespace mf::cli

static void print_version() {
  std::string avail;
  for (mf::Isa i : mf::available_isas()) avail += std::string(avail.empty() ? "" : " ") + mf::isa_name(i);
  std::printf("moreflow %s\nkernels: %s (cpu supports: %s; override with MOREFLOW_ISA)\nthreads: %d\n",
              mf::version_string(), mf::isa_name(mf::active_isa()), avail.c_str(), mf::num_threads());
  std::printf("bf16 GEMM (train.precision / --precision bf16): %s\n",
              mf::bf16_gemm_available() ? "available (AVX512_BF16)" : "not available (fp32 only)");
}

int main(int argc, char** argv) {
  CLI::App app{"moreflow: unpaired motion retargeting with codebook flow matching"};
  app.set_version_flag("--version", [] {
    print_version();
    return std::string();
  });
  int threads = 0;
  app.add_option("--threads", threads, "OpenMP threads for all kernels (default: all cores)");
  app.require_subcommand(0, 1);
  for (auto adder : mf::cli::command_registry()) adder(app);
  app.parse_complete_callback([&] {
    if (threads > 0) mf::set_num_threads(threads);
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForVersion&) {
    print_version();
    return 0;
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::string cmd;
    for (auto* sub : app.get_subcommands()) cmd = sub->get_name();
    std::fprintf(stderr, "moreflow%s%s: error: %s\n", cmd.empty() ? "" : " ", cmd.c_str(), e.what());
    return 1;
  }
  if (app.get_subcommands().empty()) {
    std::printf("%s", app.help().c_str());
  }
  return 0;
}

// `moreflow-bench SUITE [--json] [--repeats N] [--threads 1,2] [suite options]`
#include <cstdio>
#include <cstring>
#include <string>

#include "bench/suite_registry.h"

namespace mf::bench {
std::vector<Suite>& suite_registry() {
  static std::vector<Suite> r;
  return r;
}
}  // namespace mf::bench

static void usage() {
  std::printf("usage: moreflow-bench SUITE [--json] [--repeats N] [--threads 1,2] [options]\nsuites:\n");
  for (auto& s : mf::bench::suite_registry()) std::printf("  %-12s %s\n", s.name, s.help);
}

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    usage();
    return argc < 2 ? 1 : 0;
  }
  mf::bench::Args args;
  for (int i = 2; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--json") args.json = true;
    else if (a == "--repeats" && i + 1 < argc) args.repeats = std::stoi(argv[++i]);
    else if (a == "--threads" && i + 1 < argc) {
      args.threads.clear();
      std::string list = argv[++i];
      size_t pos = 0;
      while (pos <= list.size()) {
        size_t comma = list.find(',', pos);
        if (comma == std::string::npos) comma = list.size();
        args.threads.push_back(std::stoi(list.substr(pos, comma - pos)));
        pos = comma + 1;
      }
    } else args.rest.push_back(a);
  }
  for (auto& s : mf::bench::suite_registry())
    if (argv[1] == std::string(s.name)) return s.fn(args);
  std::fprintf(stderr, "moreflow-bench: unknown suite '%s'\n", argv[1]);
  usage();
  return 1;
}

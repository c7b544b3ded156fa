// Subcommands of the `moreflow` program register themselves here (one file per command,
// cli/cmd_*.cpp), so adding a command never touches main.cpp. Every command has the same shape:
// its options parse into one struct (defaults stated there), and the callback hands that struct
// to a plain function that does the work:
//
//   struct InspectArgs { std::string file; bool all = false; };
//   void run_inspect(const InspectArgs& a) { ... }
//   void add_inspect(CLI::App& app) {
//     auto a = std::make_shared<InspectArgs>();  // owned by the callback, filled by the parse
//     auto* cmd = app.add_subcommand("inspect", "...");
//     cmd->add_option("FILE", a->file, "...")->required();
//     cmd->callback([a] { run_inspect(*a); });
//   }
//   MF_REGISTER_COMMAND(add_inspect);
//
// A callback reports failure by throwing; main prints "moreflow <cmd>: error: <what>" and
// exits with status 1.
#pragma once
#include <CLI/CLI.hpp>

#include <functional>
#include <vector>

namespace mf::cli {

using CommandAdder = void (*)(CLI::App&);
std::vector<CommandAdder>& command_registry();

struct CommandRegistration {
  explicit CommandRegistration(CommandAdder adder) { command_registry().push_back(adder); }
};

}  // namespace mf::cli

#define MF_REGISTER_COMMAND(fn) static ::mf::cli::CommandRegistration mf_cmd_reg_##fn{fn}

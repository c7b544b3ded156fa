// Subcommands of the `moreflow` program register themselves here (one file per command,
// cli/cmd_*.cpp), so adding a command never touches main.cpp:
//
//   static void add_inspect(CLI::App& app) { auto* c = app.add_subcommand("inspect", "...");
//                                            c->callback([=] { ... }); }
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

// Subcommands of the `moreflow` program register themselves here (one file per command,
// cli/cmd_*.cpp), so adding a command never touches main.cpp. Every command has the same shape:
// its options parse into one struct (defaults stated there), and the callback hands that struct
// to a plain function that does the work (add_command below wires the two):
//
//   struct InspectArgs { std::string file; bool all = false; };
//   void run_inspect(const InspectArgs& a) { ... }
//   void add_inspect(CLI::App& app) {
//     auto [cmd, a] = add_command<InspectArgs>(app, "inspect", "...", run_inspect);
//     cmd->add_option("FILE", a->file, "...")->required();
//   }
//   MF_REGISTER_COMMAND(add_inspect);
//
// A callback reports failure by throwing; main prints "moreflow <cmd>: error: <what>" and
// exits with status 1.
#pragma once
#include <CLI/CLI.hpp>

#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace mf::cli {

using CommandAdder = void (*)(CLI::App&);
std::vector<CommandAdder>& command_registry();

struct CommandRegistration {
  explicit CommandRegistration(CommandAdder adder) { command_registry().push_back(adder); }
};

// A subcommand of app and the Args its options parse into (owned by the callback); the callback
// hands the filled Args to run. Declare the options on .cmd, into .args.
template <class Args>
struct Command {
  CLI::App* cmd;
  std::shared_ptr<Args> args;
};
template <class Args, class Run>
Command<Args> add_command(CLI::App& app, const std::string& name, const std::string& help, Run run) {
  auto args = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(name, help);
  cmd->callback([args, run] { run(*args); });
  return {cmd, args};
}

}  // namespace mf::cli

#define MF_REGISTER_COMMAND(fn) static ::mf::cli::CommandRegistration mf_cmd_reg_##fn{fn}

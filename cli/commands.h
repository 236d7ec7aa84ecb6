// The treeray CLI's subcommands, one file each; `args` are the command
// line after flag parsing (args[1] is the subcommand). Each returns the
// process's exit code (cli_flags.h).
#pragma once

#include <vector>

namespace treeray {

int RunRender(const std::vector<char*>& args);   // render_command.cc
int RunEdit(const std::vector<char*>& args);     // edit_command.cc
int RunAnimate(const std::vector<char*>& args);  // animate_command.cc
int RunStatus(const std::vector<char*>& args);   // status_command.cc
int RunHealth(const std::vector<char*>& args);   // status_command.cc
int RunTree(const std::vector<char*>& args);     // tree_command.cc

}  // namespace treeray

// The treeray CLI: `treeray render SCENE -o OUT [flags]` and the other
// subcommands (cli/commands.h).
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/synchronization/mutex.h"
#include "cli/commands.h"
#include "common/flag_names.h"
#include "common/image.h"

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "treeray render SCENE.json -o OUT.png [--width W] [--height H] [--spp N] "
      "[--threads T] [--stats FILE.json] [--mode accumulate|return] [--nodes N] [--capacity K] "
      "[--coordinator HOST:PORT]\n"
      "       treeray render -o OUT.png --coordinator HOST:PORT   (the loaded scene, as edited)\n"
      "       treeray edit --coordinator HOST:PORT EDITS.json...\n"
      "       treeray edit SCENE.json EDITS.json... -o OUT.png [--nodes N]\n"
      "       treeray animate SCENE.json ANIM.json -o frame%04d.png [--coordinator HOST:PORT | "
      "--nodes N]\n"
      "       treeray status --coordinator HOST:PORT [--check]\n"
      "       treeray health HOST:PORT\n"
      "       treeray tree SCENE.json --nodes N [--capacity K] [--edits M --seed S] [--json]");
  // Debian's Abseil checks every Mutex acquisition for lock-order cycles
  // (GraphCycles), which costs more than the tracing it guards; the tests
  // keep it on.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  std::vector<std::string> flag_names;
  treeray::AcceptDashedFlagNames(argc, argv, flag_names);
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() < 2) {
    std::fprintf(stderr, "usage: treeray render SCENE.json -o OUT.png [flags]\n");
    return 2;
  }
  const std::string cmd = args[1];
  if (cmd == "render") {
    const int code = treeray::RunRender(args);
    treeray::AwaitImageIo();
    return code;
  }
  if (cmd == "tree") return treeray::RunTree(args);
  if (cmd == "edit") {
    const int code = treeray::RunEdit(args);
    treeray::AwaitImageIo();
    return code;
  }
  if (cmd == "animate") {
    const int code = treeray::RunAnimate(args);
    treeray::AwaitImageIo();
    return code;
  }
  if (cmd == "status") return treeray::RunStatus(args);
  if (cmd == "health") return treeray::RunHealth(args);
  std::fprintf(
      stderr,
      "treeray: unknown command '%s' (expected: render, edit, animate, tree, status or health)\n",
      cmd.c_str());
  return 2;
}

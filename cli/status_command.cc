// `treeray status` (a cluster's slots and, with --check, its tree's
// invariants) and `treeray health` (one daemon's gRPC health service).
#include <cstdio>

#include "absl/flags/flag.h"
#include "cli/cli_flags.h"
#include "cli/commands.h"
#include "cli/remote_client.h"
#include "cli/tree_report.h"
#include "cluster/transport_flags.h"

namespace treeray {

int RunStatus(const std::vector<char*>& args) {
  const std::string address = absl::GetFlag(FLAGS_coordinator);
  if (args.size() != 2 || address.empty()) {
    std::fprintf(stderr, "usage: treeray status --coordinator HOST:PORT\n");
    return kExitBadInput;
  }
  auto cluster = RemoteFromFlags();
  if (!cluster.ok()) return Fail(cluster.status());
  auto status = RemoteStatus(*cluster);
  if (!status.ok()) return Fail(status.status());
  std::printf("%s", StatusText(*status).c_str());
  for (const wire::SlotHealth& h : status->slots())
    if (h.health() != "ok") return kExitFailure;
  if (absl::GetFlag(FLAGS_check)) {
    auto tree = RemoteInspect(*cluster);
    if (!tree.ok()) return Fail(tree.status());
    const std::vector<wire::NodeStatus> slots(tree->slots().begin(), tree->slots().end());
    const absl::Status st = CheckTreeInvariants(slots, tree->elements(), tree->copies_revision());
    uint64_t copies = 0;
    for (const wire::NodeStatus& s : slots)
      if (s.copies_revision() == tree->copies_revision()) copies += s.copies_size();
    uint64_t edits = 0;
    for (const wire::NodeStatus& s : slots) edits += s.edits();
    std::printf(
        "tree invariants: %s (%llu elements; %llu slot edits since placement; %llu copies "
        "checked)\n",
        st.ok() ? "ok" : std::string(st.message()).c_str(),
        static_cast<unsigned long long>(tree->elements()), static_cast<unsigned long long>(edits),
        static_cast<unsigned long long>(tree->copies_revision() ? copies : 0));
    if (!st.ok()) return kExitFailure;
  }
  return 0;
}

int RunHealth(const std::vector<char*>& args) {
  if (args.size() != 3) {
    std::fprintf(stderr, "usage: treeray health HOST:PORT\n");
    return kExitBadInput;
  }
  auto transport = TransportFromFlags(/*daemon=*/false);
  if (!transport.ok()) return Fail(transport.status());
  if (absl::Status st = CheckHealth(args[2], *transport); !st.ok()) {
    std::fprintf(stderr, "treeray: %s\n", std::string(st.message()).c_str());
    return kExitFailure;
  }
  std::printf("%s: serving\n", args[2]);
  return 0;
}

}  // namespace treeray

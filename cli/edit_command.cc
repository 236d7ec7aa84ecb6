// `treeray edit`: edit files applied to a running cluster's scene, or to a
// scene in this process before one frame.
#include <chrono>
#include <cstdio>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "cli/cli_flags.h"
#include "cli/commands.h"
#include "cli/embedded_scene.h"
#include "cli/frame_report.h"
#include "cli/remote_client.h"
#include "common/image.h"

namespace treeray {
namespace {

std::string EditLine(const std::string& what, const wire::EditSummary& s) {
  std::string line = absl::StrFormat(
      "treeray: %s: %u operations, %u objects changed; %llu elements out, %llu in; %llu passed "
      "between slots; "
      "%u slots rebuilt (%llu elements built); %llu elements; %.3f s",
      what, s.operations(), s.objects_changed(),
      static_cast<unsigned long long>(s.elements_removed()),
      static_cast<unsigned long long>(s.elements_inserted()),
      static_cast<unsigned long long>(s.transfers()), s.slots_rebuilt(),
      static_cast<unsigned long long>(s.elements_built()),
      static_cast<unsigned long long>(s.elements()), s.seconds());
  if (s.replaced()) absl::StrAppend(&line, "; placed again at the next frame: ", s.why_replaced());
  return line;
}

}  // namespace

// `treeray edit --coordinator H:P EDITS.json...`: each edit file to the
// loaded scene, in order. `treeray edit SCENE EDITS.json... -o OUT`: the
// same in this process (placed first), then a render.
int RunEdit(const std::vector<char*>& args) {
  const bool remote = !absl::GetFlag(FLAGS_coordinator).empty();
  const std::string out = OutputFlag();
  if ((remote && args.size() < 3) || (!remote && (args.size() < 4 || out.empty()))) {
    std::fprintf(stderr,
                 "usage: treeray edit --coordinator HOST:PORT EDITS.json...\n"
                 "       treeray edit SCENE.json EDITS.json... -o OUT.png [--nodes N]\n");
    return kExitBadInput;
  }
  if (remote) {
    auto cluster = RemoteFromFlags();
    if (!cluster.ok()) return Fail(cluster.status());
    for (size_t i = 2; i < args.size(); ++i) {
      auto text = ReadText(args[i]);
      if (!text.ok()) return Fail(text.status());
      auto summary = EditRemote(*cluster, *text, Folder(args[i]));
      if (!summary.ok()) return Fail(summary.status());
      std::printf("%s\n", EditLine(args[i], *summary).c_str());
    }
    return 0;
  }
  if (auto st = CheckOutputPath(out); !st.ok()) return Fail(st);
  auto frame = FrameFlags();
  if (!frame.ok()) return Fail(frame.status());
  // Edits end in one frame, rendered in one pass.
  frame->passes = frame->tiles = 1;
  const auto t0 = std::chrono::steady_clock::now();
  auto cluster = EmbeddedWithScene(args[2], frame->mode);
  if (!cluster.ok()) return Fail(cluster.status());
  for (size_t i = 3; i < args.size(); ++i) {
    auto text = ReadText(args[i]);
    if (!text.ok()) return Fail(text.status());
    auto summary = (*cluster)->coordinator().Edit(*text, EditFiles(*text, Folder(args[i])));
    if (!summary.ok()) return Fail(summary.status());
    std::printf("%s\n", EditLine(args[i], *summary).c_str());
  }
  auto result = (*cluster)->Render(*frame);
  if (!result.ok()) return Fail(result.status());
  if (auto st = WriteImage(result->image, out); !st.ok()) return Fail(st);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Report(out, *result, 0, frame->mode, 0, wall_s);
}

}  // namespace treeray

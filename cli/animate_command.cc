// `treeray animate SCENE ANIM.json -o frame%04d.png`: each frame rendered
// after its edits (common/animation.h), with no placement between frames.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "cli/cli_flags.h"
#include "cli/commands.h"
#include "cli/embedded_scene.h"
#include "cli/remote_client.h"
#include "common/animation.h"
#include "common/image.h"
#include "common/status_macros.h"

namespace treeray {
namespace {

// "frame%04d.png" with frame k: one %d (a width and zero flag allowed),
// %% for a percent sign.
absl::StatusOr<std::string> FramePath(const std::string& pattern, int k) {
  std::string out;
  int conversions = 0;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') {
      out += pattern[i];
      continue;
    }
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
      out += '%';
      ++i;
      continue;
    }
    size_t j = i + 1;
    const bool zero = j < pattern.size() && pattern[j] == '0';
    if (zero) ++j;
    int width = 0;
    while (j < pattern.size() && absl::ascii_isdigit(pattern[j]) && width < 100)
      width = width * 10 + (pattern[j++] - '0');
    if (j >= pattern.size() || pattern[j] != 'd')
      return absl::InvalidArgumentError(
          absl::StrCat("-o ", pattern, ": expected one %d (such as %04d) for the frame"));
    std::string num = absl::StrCat(k);
    while (static_cast<int>(num.size()) < width) num.insert(num.begin(), zero ? '0' : ' ');
    out += num;
    ++conversions;
    i = j;
  }
  if (conversions != 1)
    return absl::InvalidArgumentError(
        absl::StrCat("-o ", pattern, ": expected exactly one %d for the frame number"));
  return out;
}

// `treeray animate SCENE ANIM.json -o frame%04d.png`: each frame rendered
// after its edits (common/animation.h), with no placement between frames.
// Where the animation's frames are made: a running cluster, or a tree in
// this process.
struct FrameMaker {
  bool remote = false;
  RemoteCluster cluster;
  std::unique_ptr<EmbeddedCluster> embedded;
  FrameRequest frame;
  std::string anim_dir;  // the animation file's folder (its meshes)

  absl::StatusOr<wire::EditSummary> Edit(const std::string& edits) {
    return remote ? EditRemote(cluster, edits, anim_dir)
                  : embedded->coordinator().Edit(edits, EditFiles(edits, anim_dir));
  }
  absl::StatusOr<FrameResult> Render() {
    if (!remote) return embedded->Render(frame);
    auto r = RenderRemote(cluster, nullptr, frame, nullptr);
    if (!r.ok()) return r.status();
    return std::move(r->result);
  }
};

// Frame k: its edits, then its image at `path`; the line printed, and
// the frame's figures for --stats.
absl::StatusOr<nlohmann::json> MakeFrame(FrameMaker& maker, const Animation& anim, int k,
                                         const std::string& camera, const std::string& path) {
  const auto t0 = std::chrono::steady_clock::now();
  TR_ASSIGN_OR_RETURN(const wire::EditSummary summary, maker.Edit(FrameEdits(anim, k, camera)));
  const auto t1 = std::chrono::steady_clock::now();
  TR_ASSIGN_OR_RETURN(const FrameResult result, maker.Render());
  TR_RETURN_IF_ERROR(WriteImage(result.image, path));
  const double edit_s = std::chrono::duration<double>(t1 - t0).count();
  const double frame_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  std::printf(
      "treeray: frame %d -> %s: edit %.3f s (%llu elements out, %llu in, %llu passed, %u slots "
      "rebuilt%s), "
      "frame %.3f s (setup %.3f s)\n",
      k, path.c_str(), edit_s, static_cast<unsigned long long>(summary.elements_removed()),
      static_cast<unsigned long long>(summary.elements_inserted()),
      static_cast<unsigned long long>(summary.transfers()), summary.slots_rebuilt(),
      summary.replaced() ? "; placed again" : "", frame_s, result.stats.setup_seconds);
  return nlohmann::json{{"frame", k},
                        {"output", path},
                        {"edit_seconds", edit_s},
                        {"frame_seconds", frame_s},
                        {"setup_seconds", result.stats.setup_seconds},
                        {"trace_seconds", result.stats.trace_seconds},
                        {"elements_removed", summary.elements_removed()},
                        {"elements_inserted", summary.elements_inserted()},
                        {"transfers", summary.transfers()},
                        {"slots_rebuilt", summary.slots_rebuilt()},
                        {"elements_built", summary.elements_built()},
                        {"replaced", summary.replaced()}};
}

// The scene file's camera object as JSON text, "{}" without one.
absl::StatusOr<std::string> SceneCamera(const std::string& scene_path) {
  TR_ASSIGN_OR_RETURN(const std::string text, ReadText(scene_path));
  const nlohmann::json scene_json = nlohmann::json::parse(text, nullptr, false);
  return scene_json.is_object() && scene_json.contains("camera") ? scene_json["camera"].dump()
                                                                 : std::string("{}");
}

}  // namespace

int RunAnimate(const std::vector<char*>& args) {
  const std::string out = OutputFlag();
  if (args.size() != 4 || out.empty()) {
    std::fprintf(stderr,
                 "usage: treeray animate SCENE.json ANIM.json -o frame%%04d.png [--coordinator "
                 "HOST:PORT | --nodes N]\n");
    return kExitBadInput;
  }
  auto anim_text = ReadText(args[3]);
  if (!anim_text.ok()) return Fail(anim_text.status());
  auto anim = ParseAnimation(*anim_text);
  if (!anim.ok())
    return Fail(absl::InvalidArgumentError(absl::StrCat(args[3], ": ", anim.status().message())));
  for (int k : {0, anim->frames - 1}) {
    auto path = FramePath(out, k);
    if (!path.ok()) return Fail(path.status());
    if (auto st = CheckOutputPath(*path); !st.ok()) return Fail(st);
  }
  auto camera = SceneCamera(args[2]);
  if (!camera.ok()) return Fail(camera.status());
  auto frame = FrameFlags();
  if (!frame.ok()) return Fail(frame.status());
  FrameMaker maker;
  maker.frame = *frame;
  maker.frame.passes = maker.frame.tiles = 1;  // each frame in one pass
  maker.anim_dir = Folder(args[3]);
  maker.remote = !absl::GetFlag(FLAGS_coordinator).empty();
  if (maker.remote) {
    auto c = RemoteFromFlags();
    if (!c.ok()) return Fail(c.status());
    maker.cluster = *std::move(c);
    auto info = UploadRemote(maker.cluster, SceneToSend::File(args[2]));
    if (!info.ok()) return Fail(info.status());
  } else {
    auto c = EmbeddedWithScene(args[2], frame->mode);
    if (!c.ok()) return Fail(c.status());
    maker.embedded = *std::move(c);
  }
  nlohmann::json stats = nlohmann::json::array();
  for (int k = 0; k < anim->frames; ++k) {
    auto made = MakeFrame(maker, *anim, k, *camera, *FramePath(out, k));
    if (!made.ok()) return Fail(made.status());
    stats.push_back(*std::move(made));
  }
  const std::string stats_path = absl::GetFlag(FLAGS_stats);
  if (!stats_path.empty()) {
    std::ofstream f(stats_path);
    f << stats.dump(2) << "\n";
    if (!f) return Fail(absl::InternalError(absl::StrCat(stats_path, ": cannot write stats")));
  }
  return 0;
}

}  // namespace treeray

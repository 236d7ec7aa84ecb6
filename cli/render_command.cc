// `treeray render`: a scene rendered in this process (the embedded
// cluster of --nodes), or uploaded to a running cluster (--coordinator).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "cli/cli_flags.h"
#include "cli/commands.h"
#include "cli/frame_report.h"
#include "cli/model_scene.h"
#include "cli/progress_bar.h"
#include "cli/remote_client.h"
#include "common/image.h"
#include "common/image_rows.h"
#include "common/model_loader.h"
#include "common/scene_loader.h"
#include "common/status_macros.h"
#include "coordinator/embedded_cluster.h"

namespace treeray {
namespace {

// A one-pass frame's rows into `out` as they come (common/image_rows.h):
// the file is opened with the first rows, when the frame's size is known.
struct RowsToFile {
  explicit RowsToFile(std::string path) : path(std::move(path)) {}
  absl::Status operator()(const ImageRows& r) {
    if (!writer) {
      TR_ASSIGN_OR_RETURN(writer, ImageRowWriter::Open(path, r.width, r.height));
    }
    return writer->Write(r.first_row, r.rows, r.pixels);
  }
  absl::Status Close() {
    if (!writer) return absl::InternalError(absl::StrCat(path, ": the frame sent no rows"));
    return writer->Close();
  }
  std::string path;
  std::unique_ptr<ImageRowWriter> writer;
};

// The scene and its meshes go to a running cluster; the image comes back.
int RunRemoteRender(const SceneToSend* scene, const std::string& out, FrameRequest request,
                    std::chrono::steady_clock::time_point t0) {
  if (request.passes > 1) request.on_pass = PassWriter(out);
  if (request.tiles > 1) request.on_tile = TileWriter(out);
  RowsToFile rows(out);
  const bool streamed = request.passes == 1 && request.tiles == 1;
  if (streamed) request.on_rows = [&rows](const ImageRows& r) { return rows(r); };
  request.wait_for_node = absl::GetFlag(FLAGS_wait_for_node);
  // A cluster keeps its placement between requests: this frame balances
  // the ones after it.
  request.balance_work = absl::GetFlag(FLAGS_balance_rounds) > 0;
  if (request.wait_for_node < absl::ZeroDuration() || request.wait_for_node > absl::Hours(24))
    return Fail(absl::InvalidArgumentError("--wait-for-node: must be 0..24h"));
  ProgressBar bar("rendering");
  request.event = [&bar](const std::string& e) { bar.Say("treeray: " + e); };
  auto cluster = RemoteFromFlags();
  if (!cluster.ok()) return Fail(cluster.status());
  auto remote = RenderRemote(
      *cluster, scene, request,
      [&bar](uint64_t issued, uint64_t total, uint64_t rays) { bar.Update(issued, total, rays); });
  bar.Finish();
  if (!remote.ok()) return Fail(remote.status());
  for (const std::string& note : remote->notes)
    std::fprintf(stderr, "treeray: %s: left out: %s\n", scene ? scene->name.c_str() : "scene",
                 note.c_str());
  if (auto st = streamed ? rows.Close() : WriteImage(remote->result.image, out); !st.ok())
    return Fail(st);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Report(out, remote->result, remote->degenerate_dropped, request.mode,
                remote->upload_seconds, wall_s);
}

}  // namespace

int RunRender(const std::vector<char*>& args) {
  const bool loaded = args.size() == 2 && !absl::GetFlag(FLAGS_coordinator).empty();
  if (args.size() != 3 && !loaded) {
    std::fprintf(stderr,
                 "usage: treeray render SCENE.json -o OUT.png [flags]\n"
                 "       treeray render MODEL.glb|MODEL.gltf|MODEL.obj -o OUT.png [flags]\n"
                 "       treeray render -o OUT.png --coordinator HOST:PORT   (what the cluster has "
                 "loaded)\n");
    return kExitBadInput;
  }
  const std::string out = OutputFlag();
  if (out.empty()) return Fail(absl::InvalidArgumentError("-o OUT is required"));
  if (auto st = CheckOutputPath(out); !st.ok()) return Fail(st);
  // The image-file module loads while the scene does (PNG, PFM and .f64
  // are written without it, and its libraries cost 124 MB of resident set).
  if (const std::string lower = absl::AsciiStrToLower(out); !absl::EndsWith(lower, ".pfm") &&
                                                            !absl::EndsWith(lower, ".png") &&
                                                            !absl::EndsWith(lower, ".f64"))
    PreloadImageIo();
  auto frame = FrameFlags();
  if (!frame.ok()) return Fail(frame.status());

  const auto t0 = std::chrono::steady_clock::now();
  // A model file is rendered in the scene its file gives (cli/model_scene.h).
  std::optional<SceneToSend> send;
  if (!loaded) {
    const std::string path = args[2];
    if (IsModelFile(path)) {
      auto model = ModelSceneJson(path, frame->width, frame->height);
      if (!model.ok()) return Fail(model.status());
      // What it leaves out is said as the scene's notes, embedded or remote.
      send = SceneToSend{"", std::move(model->json),
                         std::filesystem::path(path).parent_path().string(), path};
    } else {
      send = SceneToSend::File(path);
    }
  }
  if (!absl::GetFlag(FLAGS_coordinator).empty())
    return RunRemoteRender(send ? &*send : nullptr, out, *frame, t0);
  auto scene =
      send->path.empty() ? ParseScene(send->text, send->base_dir) : LoadSceneFile(send->path);
  if (!scene.ok() && send->path.empty())
    scene = absl::Status(scene.status().code(),
                         absl::StrCat(send->name, ": ", scene.status().message()));
  if (!scene.ok()) return Fail(scene.status());
  for (const std::string& note : scene->notes)
    std::fprintf(stderr, "treeray: %s: left out: %s\n", send->name.c_str(), note.c_str());
  if (frame->width) scene->image.width = frame->width;
  if (frame->height) scene->image.height = frame->height;
  if (frame->spp) scene->render.spp = frame->spp;
  const double load_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  ProgressBar bar("rendering");
  RenderOptions options;
  auto threads = ThreadsFlag();
  if (!threads.ok()) return Fail(threads.status());
  options.threads = *threads;
  options.mode = frame->mode;
  auto nodes = EmbeddedNodesFlag(1);
  if (!nodes.ok()) return Fail(nodes.status());
  options.nodes = *nodes;
  auto capacity = ParseCapacity(absl::GetFlag(FLAGS_capacity));
  if (!capacity.ok()) return Fail(capacity.status());
  options.capacity = *capacity;
  options.copies = absl::GetFlag(FLAGS_copies);
  options.whole_copy_bytes = absl::GetFlag(FLAGS_whole_copies) ? kWholeSceneCopyBytes : 0;
  options.spread_primaries = absl::GetFlag(FLAGS_spread_primaries);
  options.balance_rounds = absl::GetFlag(FLAGS_balance_rounds);
  if (options.balance_rounds < 0 || options.balance_rounds > 16)
    return Fail(absl::InvalidArgumentError(
        absl::StrCat("--balance_rounds: ", options.balance_rounds, " out of range 0..16")));
  options.progress = [&bar](uint64_t done, uint64_t total) { bar.Update(done, total); };
  options.passes = frame->passes;
  if (options.passes > 1) options.on_pass = PassWriter(out);
  options.tiles = frame->tiles;
  if (options.tiles > 1) options.on_tile = TileWriter(out);
  RowsToFile rows(out);
  const bool streamed = options.passes == 1 && options.tiles == 1;
  if (streamed) options.on_rows = [&rows](const ImageRows& r) { return rows(r); };
  // The scene moves into the cluster: a copy would hold every element and
  // object twice while the slots build their BVHs.
  const uint64_t degenerate_dropped = scene->DegenerateDropped();
  auto result = RenderFrame(*std::move(scene), options);
  bar.Finish();
  if (!result.ok()) return Fail(result.status());
  if (auto st = streamed ? rows.Close() : WriteImage(result->image, out); !st.ok()) return Fail(st);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Report(out, *result, degenerate_dropped, frame->mode, load_s, wall_s);
}

}  // namespace treeray

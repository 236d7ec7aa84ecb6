#include "cli/embedded_scene.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "cli/cli_flags.h"
#include "common/scene_edits.h"
#include "common/scene_loader.h"
#include "common/status_macros.h"

namespace treeray {

absl::StatusOr<std::string> ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string Folder(const std::string& path) {
  const std::string d = std::filesystem::path(path).parent_path().string();
  return d.empty() ? "." : d;
}

std::map<std::string, std::string> EditFiles(const std::string& edits_json,
                                             const std::string& base_dir) {
  std::map<std::string, std::string> files;
  auto meshes = EditMeshFiles(edits_json);
  if (meshes.ok())
    for (const std::string& m : *meshes) files[m] = (std::filesystem::path(base_dir) / m).string();
  return files;
}

absl::StatusOr<std::unique_ptr<EmbeddedCluster>> EmbeddedWithScene(const std::string& scene_path,
                                                                   RecursionMode mode) {
  auto scene = LoadSceneFile(scene_path);
  if (!scene.ok()) return scene.status();
  RenderOptions options;
  TR_ASSIGN_OR_RETURN(options.threads, ThreadsFlag());
  options.mode = mode;
  TR_ASSIGN_OR_RETURN(options.nodes, EmbeddedNodesFlag(1));
  auto capacity = ParseCapacity(absl::GetFlag(FLAGS_capacity));
  if (!capacity.ok()) return capacity.status();
  options.capacity = *capacity;
  options.copies = absl::GetFlag(FLAGS_copies);
  options.whole_copy_bytes = absl::GetFlag(FLAGS_whole_copies) ? kWholeSceneCopyBytes : 0;
  options.spread_primaries = absl::GetFlag(FLAGS_spread_primaries);
  auto cluster = EmbeddedCluster::Start(options);
  if (!cluster.ok()) return cluster.status();
  const std::string dir = Folder(scene_path);
  wire::SceneInfo info;
  info.set_elements(scene->elements.size());
  info.set_degenerate_dropped(scene->DegenerateDropped());
  (*cluster)->coordinator().LoadScene(
      SceneSource::FromSceneFile(
          *std::move(scene), scene_path,
          [dir](const std::string& f) { return (std::filesystem::path(dir) / f).string(); }),
      0, info);
  if (absl::Status st = (*cluster)->coordinator().Place(); !st.ok()) return st;
  return cluster;
}

}  // namespace treeray

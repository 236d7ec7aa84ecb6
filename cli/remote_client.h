// The CLI's side of a remote cluster: upload a scene with the mesh files it
// names, render with a stream of progress and image tiles, and ask for the
// cluster's status.
#pragma once

#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "cluster/transport.h"
#include "coordinator/frame_request.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

// A coordinator as the CLI reaches it.
struct RemoteCluster {
  std::string address;  // HOST:PORT
  Transport transport;  // plaintext, or TLS with the cluster's CA
  std::string token;    // sent when not empty
};

struct RemoteRender {
  FrameResult result;
  uint64_t degenerate_dropped = 0;
  std::vector<std::string>
      notes;  // what the scene's models leave out, as the coordinator read them
  double upload_seconds = 0;
};

// A scene to upload: the JSON file at `path`, or (path empty) the JSON
// `text` made here, as for a model rendered directly. Its file names are
// relative to `base_dir`; `name` names it in messages.
struct SceneToSend {
  std::string path;
  std::string text;
  std::string base_dir;
  std::string name;
  static SceneToSend File(const std::string& path);
};

// `progress(pixels_issued, pixels_total, rays_traced)` is called as updates
// come, `request.event` with what the frame survived (a lost node), and
// `request.on_pass` after each pass of a progressive frame.
// A null `scene` renders what the coordinator has loaded (as edited),
// uploading nothing.
absl::StatusOr<RemoteRender> RenderRemote(
    const RemoteCluster& coordinator, const SceneToSend* scene, const FrameRequest& request,
    const std::function<void(uint64_t, uint64_t, uint64_t)>& progress);

// Uploads a scene and the mesh and model files it names, with each model's
// side files (a .gltf's buffers, an OBJ's MTL); loaded (and placed at the
// next frame) unless the coordinator holds those bytes.
absl::StatusOr<wire::SceneInfo> UploadRemote(const RemoteCluster& coordinator,
                                             const SceneToSend& scene);

// Sends an edit file (its text; inserted objects' mesh files are read
// relative to `base_dir`) to the loaded scene.
absl::StatusOr<wire::EditSummary> EditRemote(const RemoteCluster& coordinator,
                                             const std::string& edits_json,
                                             const std::string& base_dir);

// Every slot's interval state, for the invariant check.
absl::StatusOr<wire::TreeInspection> RemoteInspect(const RemoteCluster& coordinator);

absl::StatusOr<wire::ClusterStatus> RemoteStatus(const RemoteCluster& coordinator);
// The gRPC health service of a node or coordinator at `address`: OK when it
// says SERVING.
absl::Status CheckHealth(const std::string& address, const Transport& transport);
// One line per slot: slot, code, address, elements, fill, rays handled, health.
std::string StatusText(const wire::ClusterStatus& status);

}  // namespace treeray

#include "cli/remote_client.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "cluster/grpc_status.h"
#include "common/model_loader.h"
#include "common/scene_edits.h"
#include "common/scene_loader.h"
#include "common/status_macros.h"
#include "coordinator/upload_rules.h"
#include "proto/health.grpc.pb.h"

namespace treeray {
namespace {

constexpr size_t kChunkBytes = 1 << 20;

std::unique_ptr<wire::CoordinatorService::Stub> Connect(const RemoteCluster& c) {
  return wire::CoordinatorService::NewStub(c.transport.Channels()(c.address));
}

void Authenticate(const RemoteCluster& c, grpc::ClientContext& ctx) {
  if (!c.token.empty()) ctx.AddMetadata(kTokenMetadata, "Bearer " + c.token);
}

// `reached`: an earlier call on this connection got through, so a failure
// now is the coordinator going away, not a transport mismatch to hint at.
absl::Status Remote(const RemoteCluster& c, const char* what, const grpc::Status& st,
                    bool reached = false) {
  const absl::Status s = ToAbsl(st);
  // The coordinator's own words for bad input stay bad input (exit 2).
  if (s.code() == absl::StatusCode::kInvalidArgument || s.code() == absl::StatusCode::kNotFound)
    return s;
  return absl::Status(s.code(),
                      absl::StrCat("coordinator ", c.address, ": ", what, ": ", s.message(),
                                   reached ? std::string() : c.transport.Hint(st)));
}

absl::Status SendFile(grpc::ClientWriter<wire::FileChunk>& writer, const std::string& local,
                      const std::string& name, bool is_scene) {
  std::ifstream in(local, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(local, ": cannot open"));
  std::string buf(kChunkBytes, '\0');
  bool sent_any = false;
  while (in || !sent_any) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    const std::streamsize got = in.gcount();
    if (got <= 0 && sent_any) break;
    wire::FileChunk chunk;
    chunk.set_path(name);
    chunk.set_is_scene(is_scene);
    chunk.set_data(buf.data(), static_cast<size_t>(std::max<std::streamsize>(0, got)));
    if (!writer.Write(chunk)) return absl::UnavailableError("upload stream broke");
    sent_any = true;
  }
  return absl::OkStatus();
}

// `text` as the chunks of a file named `name`.
absl::Status SendText(grpc::ClientWriter<wire::FileChunk>& writer, const std::string& text,
                      const std::string& name, bool is_scene) {
  size_t at = 0;
  do {
    const size_t n = std::min(kChunkBytes, text.size() - at);
    wire::FileChunk chunk;
    chunk.set_path(name);
    chunk.set_is_scene(is_scene);
    chunk.set_data(text.data() + at, n);
    if (!writer.Write(chunk)) return absl::UnavailableError("upload stream broke");
    at += n;
  } while (at < text.size());
  return absl::OkStatus();
}

}  // namespace

SceneToSend SceneToSend::File(const std::string& path) {
  return {path, "", std::filesystem::path(path).parent_path().string(), path};
}

absl::StatusOr<wire::SceneInfo> UploadRemote(const RemoteCluster& coordinator,
                                             const SceneToSend& scene) {
  const std::string& where = scene.name;
  // Only the file names are read here; the coordinator parses and checks
  // the scene (errors come back with their JSON path).
  absl::StatusOr<std::vector<MeshReference>> refs;
  if (!scene.path.empty()) {
    std::ifstream in(scene.path, std::ios::binary);
    if (!in) return absl::NotFoundError(absl::StrCat(scene.path, ": cannot open scene file"));
    refs = SceneMeshReferences(in);
  } else {
    std::istringstream in(scene.text);
    refs = SceneMeshReferences(in);
  }
  if (!refs.ok()) return refs.status();
  const std::filesystem::path base = scene.base_dir;
  std::vector<std::string> files;
  // The coordinator reads only what the upload carries, by names it
  // accepts (coordinator/upload_rules.h): said here before anything is sent.
  auto add = [&](const std::string& file, const std::string& json_path) -> absl::Status {
    if (absl::Status named = CheckUploadName(file); !named.ok())
      return absl::InvalidArgumentError(absl::StrCat(where, ": ", json_path, ": ", QuotedName(file),
                                                     " cannot be sent: ", named.message()));
    if (!std::filesystem::exists(base / file))
      return absl::NotFoundError(
          absl::StrCat(where, ": ", json_path, ": file not found: ", (base / file).string()));
    if (std::find(files.begin(), files.end(), file) == files.end()) files.push_back(file);
    return absl::OkStatus();
  };
  for (const MeshReference& r : *refs) {
    TR_RETURN_IF_ERROR(add(r.file, r.json_path));
    if (!r.model) continue;
    TR_ASSIGN_OR_RETURN(std::vector<std::string> side, ModelSideFiles((base / r.file).string()));
    for (const std::string& uri : side) {
      absl::StatusOr<std::string> name = SideFileName(r.file, uri);
      if (!name.ok())
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": ", r.json_path, ": ", r.file, ": ", name.status().message()));
      TR_RETURN_IF_ERROR(add(*name, absl::StrCat(r.json_path, " (", r.file, ")")));
    }
  }
  if (files.size() > kMaxUploadFiles)
    return absl::InvalidArgumentError(absl::StrCat(where, ": ", files.size(),
                                                   " mesh and model files (an upload carries at "
                                                   "most ",
                                                   kMaxUploadFiles, ")"));
  auto stub = Connect(coordinator);
  grpc::ClientContext ctx;
  Authenticate(coordinator, ctx);
  wire::SceneInfo info;
  auto writer = stub->UploadScene(&ctx, &info);
  absl::Status st = scene.path.empty() ? SendText(*writer, scene.text, "scene.json", true)
                                       : SendFile(*writer, scene.path, "scene.json", true);
  for (const std::string& m : files)
    if (st.ok()) st = SendFile(*writer, (base / m).string(), m, false);
  writer->WritesDone();
  const grpc::Status done = writer->Finish();
  if (!done.ok()) return Remote(coordinator, "upload", done);
  if (!st.ok()) return st;
  return info;
}

absl::StatusOr<RemoteRender> RenderRemote(
    const RemoteCluster& coordinator, const SceneToSend* scene, const FrameRequest& request,
    const std::function<void(uint64_t, uint64_t, uint64_t)>& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  RemoteRender out;
  if (scene != nullptr) {
    auto info = UploadRemote(coordinator, *scene);
    if (!info.ok()) return info.status();
    out.degenerate_dropped = info->degenerate_dropped();
    out.notes.assign(info->notes().begin(), info->notes().end());
  }
  out.upload_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  auto stub = Connect(coordinator);

  wire::RenderRequest req;
  req.set_width(static_cast<uint32_t>(request.width));
  req.set_height(static_cast<uint32_t>(request.height));
  req.set_spp(static_cast<uint32_t>(request.spp));
  req.set_mode(request.mode == RecursionMode::kAccumulate ? wire::MODE_ACCUMULATE
                                                          : wire::MODE_RETURN);
  req.set_wait_for_node_ms(static_cast<uint32_t>(absl::ToInt64Milliseconds(request.wait_for_node)));
  req.set_passes(static_cast<uint32_t>(std::max(1, request.passes)));
  req.set_tiles(static_cast<uint32_t>(std::max(1, request.tiles)));
  req.set_balance_work(request.balance_work);
  grpc::ClientContext ctx;
  Authenticate(coordinator, ctx);
  auto reader = stub->Render(&ctx, req);
  wire::RenderUpdate u;
  Image& img = out.result.image;
  bool have_summary = false;
  // With on_rows, whole rows go on as the tiles complete them: the client
  // holds at most a tile and a row, not the frame.
  const bool rows_only = request.on_rows && request.passes <= 1 && request.tiles <= 1;
  std::vector<Vec3> pending;  // pixels from row `next_row` on
  int next_row = 0;
  absl::Status rows_status;
  while (reader->Read(&u)) {
    if (u.has_progress()) {
      if (progress)
        progress(u.progress().pixels_issued(), u.progress().pixels_total(),
                 u.progress().rays_traced());
    } else if (u.has_tile() && rows_only) {
      const wire::ImageTile& t = u.tile();
      const size_t count = static_cast<size_t>(t.rgb_size()) / 3;
      const uint64_t expected = static_cast<uint64_t>(next_row) * t.width() + pending.size();
      if (t.width() < 1 || t.width() > 65536 || t.height() < 1 || t.height() > 65536 ||
          t.rgb_size() % 3 != 0 || t.first_pixel() != expected ||
          (img.width != 0 && (img.width != static_cast<int>(t.width()) ||
                              img.height != static_cast<int>(t.height()))) ||
          expected + count > static_cast<uint64_t>(t.width()) * t.height())
        return absl::InternalError(
            absl::StrCat("coordinator ", coordinator.address,
                         ": an image tile out of order or outside the image"));
      img.width = static_cast<int>(t.width());
      img.height = static_cast<int>(t.height());
      for (size_t i = 0; i < count; ++i)
        pending.emplace_back(t.rgb(3 * i), t.rgb(3 * i + 1), t.rgb(3 * i + 2));
      const int rows = static_cast<int>(pending.size() / t.width());
      if (rows > 0 && rows_status.ok()) {
        rows_status =
            request.on_rows(ImageRows{img.width, img.height, next_row, rows, pending.data()});
        if (!rows_status.ok()) ctx.TryCancel();
        pending.erase(pending.begin(), pending.begin() + static_cast<ptrdiff_t>(rows) * img.width);
        next_row += rows;
      }
    } else if (u.has_tile()) {
      const wire::ImageTile& t = u.tile();
      if (img.pixels.empty())
        img = Image(static_cast<int>(t.width()), static_cast<int>(t.height()));
      const size_t count = static_cast<size_t>(t.rgb_size()) / 3;
      if (t.rgb_size() % 3 != 0 || t.first_pixel() + count > img.pixels.size())
        return absl::InternalError(
            absl::StrCat("coordinator ", coordinator.address, ": an image tile outside the image"));
      for (size_t i = 0; i < count; ++i)
        img.pixels[t.first_pixel() + i] = Vec3(t.rgb(3 * i), t.rgb(3 * i + 1), t.rgb(3 * i + 2));
    } else if (u.has_pass()) {
      if (img.pixels.empty())
        return absl::InternalError(
            absl::StrCat("coordinator ", coordinator.address, ": a pass without an image"));
      const wire::PassDone& d = u.pass();
      const PassImage p{static_cast<int>(d.pass()),
                        static_cast<int>(d.passes()),
                        static_cast<int>(d.samples()),
                        static_cast<int>(d.spp()),
                        d.seconds(),
                        &img,
                        static_cast<int>(d.tile()),
                        static_cast<int>(d.tiles()),
                        d.first_pixel(),
                        d.pixel_count()};
      const auto& callback = d.tile() > 0 ? request.on_tile : request.on_pass;
      if (callback) callback(p);
    } else if (u.has_event()) {
      if (request.event) request.event(u.event());
    } else if (u.has_summary()) {
      out.result.stats = FromWire(u.summary());
      have_summary = true;
    }
  }
  const grpc::Status st = reader->Finish();
  if (!rows_status.ok()) return rows_status;
  if (!st.ok())
    return Remote(coordinator, "render", st, /*reached=*/true);  // the upload got through
  if (rows_only) {
    if (img.height == 0 || next_row != img.height || !have_summary)
      return absl::InternalError(absl::StrCat("coordinator ", coordinator.address,
                                              ": render ended after ", next_row, " of ", img.height,
                                              " rows"));
    return out;
  }
  if (img.pixels.empty() || !have_summary)
    return absl::InternalError(
        absl::StrCat("coordinator ", coordinator.address, ": render ended without an image"));
  return out;
}

absl::StatusOr<wire::EditSummary> EditRemote(const RemoteCluster& coordinator,
                                             const std::string& edits_json,
                                             const std::string& base_dir) {
  auto meshes = EditMeshFiles(edits_json);
  if (!meshes.ok()) return meshes.status();
  const std::filesystem::path base(base_dir);
  for (const std::string& m : *meshes)
    if (absl::Status named = CheckUploadName(m); !named.ok())
      return absl::InvalidArgumentError(
          absl::StrCat("edits: mesh file ", QuotedName(m), " cannot be sent: ", named.message()));
  for (const std::string& m : *meshes)
    if (!std::filesystem::exists(base / m))
      return absl::NotFoundError(absl::StrCat("edits: mesh file not found: ", (base / m).string()));
  auto stub = Connect(coordinator);
  grpc::ClientContext ctx;
  Authenticate(coordinator, ctx);
  wire::EditSummary summary;
  auto writer = stub->EditScene(&ctx, &summary);
  wire::FileChunk chunk;
  chunk.set_path("edits.json");
  chunk.set_is_scene(true);
  chunk.set_data(edits_json);
  absl::Status st =
      writer->Write(chunk) ? absl::OkStatus() : absl::UnavailableError("edit stream broke");
  for (const std::string& m : *meshes)
    if (st.ok()) st = SendFile(*writer, (base / m).string(), m, false);
  writer->WritesDone();
  const grpc::Status done = writer->Finish();
  if (!done.ok()) return Remote(coordinator, "edit", done);
  if (!st.ok()) return st;
  return summary;
}

absl::StatusOr<wire::TreeInspection> RemoteInspect(const RemoteCluster& coordinator) {
  auto stub = Connect(coordinator);
  grpc::ClientContext ctx;
  Authenticate(coordinator, ctx);
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  wire::TreeInspection out;
  const grpc::Status st = stub->InspectTree(&ctx, wire::Empty(), &out);
  if (!st.ok()) return Remote(coordinator, "inspect", st);
  return out;
}

absl::StatusOr<wire::ClusterStatus> RemoteStatus(const RemoteCluster& coordinator) {
  auto stub = Connect(coordinator);
  grpc::ClientContext ctx;
  Authenticate(coordinator, ctx);
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  wire::ClusterStatus status;
  const grpc::Status st = stub->Status(&ctx, wire::Empty(), &status);
  if (!st.ok()) return Remote(coordinator, "status", st);
  return status;
}

absl::Status CheckHealth(const std::string& address, const Transport& transport) {
  auto stub = grpc::health::v1::Health::NewStub(transport.Channels()(address));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
  grpc::health::v1::HealthCheckResponse reply;
  const grpc::Status st = stub->Check(&ctx, grpc::health::v1::HealthCheckRequest(), &reply);
  if (!st.ok())
    return absl::UnavailableError(
        absl::StrCat(address, ": health: ", st.error_message(), transport.Hint(st)));
  if (reply.status() != grpc::health::v1::HealthCheckResponse::SERVING)
    return absl::UnavailableError(absl::StrCat(address, ": not serving"));
  return absl::OkStatus();
}

std::string StatusText(const wire::ClusterStatus& s) {
  std::string out = absl::StrFormat(
      "%u of %u slots registered; scene %s (%llu elements)\n", s.registered(), s.slot_count(),
      s.scene_loaded() ? "loaded" : "not loaded", static_cast<unsigned long long>(s.elements()));
  out += absl::StrFormat("%-5s %-8s %-24s %10s %6s %14s %9s %9s  %s\n", "slot", "code", "address",
                         "elements", "fill", "rays handled", "rss MB", "heap MB", "health");
  if (s.spares_size() > 0) out += absl::StrCat("spares: ", absl::StrJoin(s.spares(), ", "), "\n");
  for (const wire::SlotHealth& h : s.slots())
    out += absl::StrFormat(
        "%-5u %-8s %-24s %10llu %6.2f %14llu %9.1f %9.1f  %s\n", h.slot(), h.code(),
        h.address().empty() ? "-" : h.address(), static_cast<unsigned long long>(h.elements()),
        h.fill(), static_cast<unsigned long long>(h.rays_handled()), h.resident_bytes() / 1048576.0,
        h.heap_in_use_bytes() / 1048576.0, h.health());
  return out;
}

}  // namespace treeray

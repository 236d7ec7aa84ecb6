#include "coordinator/coordinator_service.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>

#include "absl/strings/str_cat.h"
#include "cluster/frame_stats.h"
#include "cluster/grpc_status.h"
#include "cluster/transport.h"
#include "coordinator/node_calls.h"
#include "coordinator/upload_rules.h"

namespace treeray {
namespace {

constexpr uint32_t kPixelsPerImageTile = 1 << 16;

// Reads a stream of file chunks as an upload sends them: the chunks of the
// main file (is_scene) go to `main`, every other file into `dir` under a
// name of its own (f0.ply, ...: no sent path can point outside it), with
// `stored` mapping its "file" string to that path. `what` names the call in
// errors; `fingerprint` hashes every path and byte that came.
grpc::Status ReceiveFiles(grpc::ServerReader<wire::FileChunk>* reader,
                          const std::filesystem::path& dir, uint64_t max_bytes, const char* what,
                          const std::function<void(const std::string&)>& main,
                          std::map<std::string, std::string>& stored, bool* have_main,
                          uint64_t* fingerprint) {
  std::string current;
  std::ofstream file;
  wire::FileChunk chunk;
  uint64_t total = 0;
  size_t names = 0;  // bytes of the distinct names so far
  *fingerprint = 1469598103934665603ull;
  while (reader->Read(&chunk)) {
    *fingerprint = (*fingerprint * 1099511628211ull) ^ std::hash<std::string>()(chunk.path());
    *fingerprint = (*fingerprint * 1099511628211ull) ^ std::hash<std::string>()(chunk.data());
    // Names and chunks count as well as data: an upload of empty files
    // under long names is bounded like any other.
    total += chunk.data().size() + chunk.path().size() + kUploadChunkOverheadBytes;
    if (total > max_bytes)
      return grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat(what, ": more than ", max_bytes,
                       " bytes with the files' names (the coordinator's --max-upload)"));
    if (chunk.is_scene()) {
      main(chunk.data());
      *have_main = true;
      continue;
    }
    if (chunk.path() != current || !file.is_open()) {
      if (file.is_open()) file.close();
      current = chunk.path();
      auto it = stored.find(current);
      if (it == stored.end()) {
        if (absl::Status named = CheckUploadName(current); !named.ok())
          return grpc::Status(
              grpc::StatusCode::INVALID_ARGUMENT,
              absl::StrCat(what, ": file ", QuotedName(current), " is refused: ", named.message()));
        names += current.size();
        if (stored.size() >= kMaxUploadFiles || names > kMaxUploadNamesBytes)
          return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                              absl::StrCat(what, ": more than ", kMaxUploadFiles, " files or ",
                                           kMaxUploadNamesBytes, " bytes of file names"));
        const std::string ext = std::filesystem::path(current).extension().string();
        it = stored.emplace(current, (dir / absl::StrCat("f", stored.size(), ext)).string()).first;
        file.open(it->second, std::ios::binary);
      } else {
        file.open(it->second, std::ios::binary | std::ios::app);
      }
      if (!file)
        return grpc::Status(grpc::StatusCode::INTERNAL,
                            absl::StrCat(what, ": cannot store ", QuotedName(current)));
    }
    file.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
  }
  return grpc::Status::OK;
}

// A folder of its own under the temporary directory (`pattern` ends in
// XXXXXX), removed with everything in it when this goes, unless `d` was
// cleared (it was handed on). Empty `d`: it could not be made.
struct PrivateFolder {
  explicit PrivateFolder(const char* pattern) {
    std::string tmpl = (std::filesystem::temp_directory_path() / pattern).string();
    if (mkdtemp(tmpl.data()) != nullptr) d = tmpl;
  }
  ~PrivateFolder() {
    std::error_code ec;
    if (!d.empty()) std::filesystem::remove_all(d, ec);
  }
  PrivateFolder(const PrivateFolder&) = delete;
  PrivateFolder& operator=(const PrivateFolder&) = delete;
  std::filesystem::path d;
};

// A render's stream of updates: progress at most every 100 ms, the
// image (whole, or a tile's pixels) and each pass's end, events.
class RenderStream {
 public:
  explicit RenderStream(grpc::ServerWriter<wire::RenderUpdate>* writer)
      : writer_(writer), start_(Clock::now()), last_(start_ - std::chrono::seconds(1)) {}

  // The frame a request asks for, its callbacks writing to this stream.
  FrameRequest Request(const wire::RenderRequest& request, grpc::ServerContext* ctx) {
    FrameRequest fr;
    fr.width = static_cast<int>(request.width());
    fr.height = static_cast<int>(request.height());
    fr.spp = static_cast<int>(request.spp());
    fr.mode = request.mode() == wire::MODE_ACCUMULATE ? RecursionMode::kAccumulate
                                                      : RecursionMode::kReturn;
    fr.cancelled = [ctx] { return ctx->IsCancelled(); };
    fr.wait_for_node = absl::Milliseconds(request.wait_for_node_ms());
    fr.event = [this](const std::string& event) {
      wire::RenderUpdate u;
      u.set_event(event);
      writer_->Write(u);
    };
    fr.progress = [this](uint64_t issued, uint64_t total, uint64_t rays) {
      Progress(issued, total, rays);
    };
    fr.passes = request.passes() > 1 ? static_cast<int>(request.passes()) : 1;
    fr.tiles = request.tiles() > 1 ? static_cast<int>(request.tiles()) : 1;
    fr.balance_work = request.balance_work();
    // A one-pass frame's rows go out as each strip ends, and so do the
    // pixels of a progressive or tiled one, before the tile's or pass's
    // end: the coordinator holds a strip, not the frame.
    if (fr.passes == 1 && fr.tiles == 1) {
      fr.on_rows = [this](const ImageRows& r) {
        const uint32_t first = static_cast<uint32_t>(r.first_row) * static_cast<uint32_t>(r.width);
        const uint32_t count = static_cast<uint32_t>(r.rows) * static_cast<uint32_t>(r.width);
        gone_ = gone_ || !SendPixels(r.width, r.height, r.pixels, first, first + count);
        return gone_ ? absl::CancelledError("render: the client went away") : absl::OkStatus();
      };
    } else {
      fr.on_pixels = [this](const PixelSpan& p) {
        const uint32_t first = static_cast<uint32_t>(p.first_pixel);
        gone_ = gone_ || !SendPixels(p.width, p.height, p.pixels, first,
                                     first + static_cast<uint32_t>(p.count));
      };
      fr.on_tile = [this](const PassImage& p) { gone_ = gone_ || !SendDone(p); };
      fr.on_pass = [this](const PassImage& p) { gone_ = gone_ || !SendDone(p); };
    }
    return fr;
  }
  // The client stopped reading during the frame.
  bool gone() const { return gone_; }

 private:
  void Progress(uint64_t issued, uint64_t total, uint64_t rays) {
    if (Clock::now() - last_ < std::chrono::milliseconds(100)) return;
    last_ = Clock::now();
    wire::RenderUpdate u;
    u.mutable_progress()->set_pixels_issued(issued);
    u.mutable_progress()->set_pixels_total(total);
    u.mutable_progress()->set_rays_traced(rays);
    u.mutable_progress()->set_seconds(SecondsSince(start_));
    writer_->Write(u);
  }
  bool SendPixels(const Image& img, uint32_t from, uint32_t end) {
    return SendPixels(img.width, img.height, img.pixels.data() + from, from, end);
  }
  // Pixels [from, end) of a width x height frame as ImageTile messages, in
  // order; `pixels` holds them from pixel `from` on.
  bool SendPixels(int width, int height, const Vec3* pixels, uint32_t from, uint32_t end) {
    for (uint32_t first = from; first < end; first += kPixelsPerImageTile) {
      wire::RenderUpdate u;
      wire::ImageTile& t = *u.mutable_tile();
      t.set_width(static_cast<uint32_t>(width));
      t.set_height(static_cast<uint32_t>(height));
      t.set_first_pixel(first);
      for (uint32_t i = first; i < std::min(end, first + kPixelsPerImageTile); ++i)
        for (int c = 0; c < 3; ++c) t.add_rgb(pixels[i - from][c]);
      if (!writer_->Write(u)) return false;
    }
    return true;
  }
  bool SendDone(const PassImage& p) {
    wire::RenderUpdate u;
    wire::PassDone& d = *u.mutable_pass();
    d.set_pass(static_cast<uint32_t>(p.pass));
    d.set_passes(static_cast<uint32_t>(p.passes));
    d.set_samples(static_cast<uint32_t>(p.samples));
    d.set_spp(static_cast<uint32_t>(p.spp));
    d.set_seconds(p.seconds);
    d.set_tile(static_cast<uint32_t>(p.tile));
    d.set_tiles(static_cast<uint32_t>(p.tiles));
    d.set_first_pixel(p.first_pixel);
    d.set_pixel_count(p.pixel_count);
    return writer_->Write(u);
  }

  grpc::ServerWriter<wire::RenderUpdate>* writer_;
  const Clock::time_point start_;
  Clock::time_point last_;
  bool gone_ = false;
};

}  // namespace

grpc::Status CoordinatorServiceImpl::Authorize(grpc::ServerContext* ctx, const char* what,
                                               bool node_call) const {
  if (node_call && options_.tls) {
    if (ctx->auth_context() && ctx->auth_context()->IsPeerAuthenticated()) return grpc::Status::OK;
    if (options_.token.empty())
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          absl::StrCat("unauthenticated: ", what,
                                       ": a node must show a certificate from the "
                                       "cluster's CA (--tls-cert, --tls-key)"));
  }
  return CheckCaller(*ctx, options_.token, /*certificate_suffices=*/false, what);
}

grpc::Status CoordinatorServiceImpl::Register(grpc::ServerContext* ctx,
                                              const wire::RegisterRequest* request,
                                              wire::RegisterReply* reply) {
  if (grpc::Status auth = Authorize(ctx, "register", true); !auth.ok()) return auth;
  auto slot = coordinator_->Register(request->address(), request->slot(), request->memory_bytes());
  if (!slot.ok()) return ToGrpc(slot.status());
  reply->set_slot(*slot);
  reply->set_slot_count(coordinator_->slot_count());
  reply->set_cluster_key(coordinator_->cluster_key());
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::UploadScene(grpc::ServerContext* ctx,
                                                 grpc::ServerReader<wire::FileChunk>* reader,
                                                 wire::SceneInfo* info) {
  if (grpc::Status auth = Authorize(ctx, "upload", false); !auth.ok()) return auth;
  // Files go to a private folder under their own names (f0.ply, ...), so
  // that no uploaded path can point outside it.
  PrivateFolder cleanup("treeray-upload-XXXXXX");
  if (cleanup.d.empty())
    return grpc::Status(grpc::StatusCode::INTERNAL, "upload: cannot make a folder");
  const std::filesystem::path dir = cleanup.d;
  // The folder is the scene's once it is loaded (it refills restarted
  // nodes); until then, and for a refused scene, it is removed here.
  const std::string scene_path = (dir / "scene.json").string();
  std::ofstream scene_file(scene_path, std::ios::binary);
  if (!scene_file)
    return grpc::Status(grpc::StatusCode::INTERNAL, "upload: cannot store the scene");
  bool have_scene = false;
  std::map<std::string, std::string> stored;  // "file" string -> path here
  uint64_t fingerprint = 0;
  const grpc::Status received = ReceiveFiles(
      reader, dir, options_.max_upload_bytes, "upload",
      [&scene_file](const std::string& data) {
        scene_file.write(data.data(), static_cast<std::streamsize>(data.size()));
      },
      stored, &have_scene, &fingerprint);
  if (!received.ok()) return received;
  if (!have_scene)
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "upload: no scene file was sent");
  // The scene already held, byte for byte: nothing to load or place again.
  if (auto same = coordinator_->SceneWithFingerprint(fingerprint)) {
    *info = *same;
    return grpc::Status::OK;
  }
  scene_file.close();
  if (!scene_file)
    return grpc::Status(grpc::StatusCode::INTERNAL, "upload: cannot store the scene");
  // Validated as a stream, its elements not kept: the coordinator's memory
  // does not grow with the scene.
  cleanup.d.clear();
  auto scene = SceneSource::FromUpload(dir, scene_path, stored);
  if (!scene.ok()) return ToGrpc(scene.status());
  info->set_elements((*scene)->element_count());
  info->set_degenerate_dropped((*scene)->degenerate_dropped());
  for (const std::string& note : (*scene)->scene().notes) info->add_notes(note);
  coordinator_->LoadScene(*std::move(scene), fingerprint, *info);
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::Render(grpc::ServerContext* ctx,
                                            const wire::RenderRequest* request,
                                            grpc::ServerWriter<wire::RenderUpdate>* writer) {
  if (grpc::Status auth = Authorize(ctx, "render", false); !auth.ok()) return auth;
  // Frames run one at a time; a bounded number wait for their turn.
  struct Admission {
    std::atomic<int>& n;
    ~Admission() { n.fetch_sub(1); }
  } admission{renders_};
  if (renders_.fetch_add(1) >= options_.max_renders)
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("render: ", options_.max_renders,
                     " renders are already running or waiting (the coordinator's --max-renders)"));
  if (!wire::RecursionMode_IsValid(request->mode()))
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "render: unknown mode");
  RenderStream stream(writer);
  FrameRequest fr = stream.Request(*request, ctx);
  auto result = coordinator_->RenderFrame(fr);
  if (stream.gone()) return grpc::Status(grpc::StatusCode::CANCELLED, "render: client went away");
  if (!result.ok()) return ToGrpc(result.status());
  // Every pixel went already: in rows, tiles or passes.
  wire::RenderUpdate u;
  ToWire(result->stats, *u.mutable_summary());
  writer->Write(u);
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::Status(grpc::ServerContext* ctx, const wire::Empty*,
                                            wire::ClusterStatus* status) {
  if (grpc::Status auth = Authorize(ctx, "status", false); !auth.ok()) return auth;
  *status = coordinator_->Status();
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::InspectTree(grpc::ServerContext* ctx, const wire::Empty*,
                                                 wire::TreeInspection* out) {
  if (grpc::Status auth = Authorize(ctx, "inspect", false); !auth.ok()) return auth;
  auto slots = coordinator_->InspectSlots();
  if (!slots.ok()) return ToGrpc(slots.status());
  for (wire::NodeStatus& s : *slots) *out->add_slots() = std::move(s);
  out->set_elements(coordinator_->element_count());
  out->set_copies_revision(coordinator_->CopiesRevision());
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::EditScene(grpc::ServerContext* ctx,
                                               grpc::ServerReader<wire::FileChunk>* reader,
                                               wire::EditSummary* summary) {
  if (grpc::Status auth = Authorize(ctx, "edit", false); !auth.ok()) return auth;
  // The edit file in memory (it is small); mesh files to a private
  // folder under their own names, as for an upload.
  PrivateFolder cleanup("treeray-edit-XXXXXX");
  if (cleanup.d.empty())
    return grpc::Status(grpc::StatusCode::INTERNAL, "edit: cannot make a folder");
  std::string edits;
  bool have_edits = false;
  std::map<std::string, std::string> stored;
  uint64_t fingerprint = 0;
  const grpc::Status received = ReceiveFiles(
      reader, cleanup.d, options_.max_upload_bytes, "edit",
      [&edits](const std::string& data) { edits += data; }, stored, &have_edits, &fingerprint);
  if (!received.ok()) return received;
  if (!have_edits)
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "edit: no edit file was sent");
  auto result = coordinator_->Edit(edits, std::move(stored));
  if (!result.ok()) return ToGrpc(result.status());
  *summary = *std::move(result);
  return grpc::Status::OK;
}

}  // namespace treeray

#include "node/node_service.h"

#include <chrono>
#include <thread>

#include "absl/strings/str_cat.h"
#include "cluster/film_wire.h"
#include "cluster/grpc_status.h"
#include "cluster/scene_wire.h"
#include "cluster/transport.h"
#include "common/cpu_time.h"
#include "common/process_memory.h"

namespace treeray {
namespace {

// A stream that is refused before it starts (no frame here).
class RefusedStream final : public grpc::ServerReadReactor<wire::RayBatch> {
 public:
  explicit RefusedStream(grpc::Status why) { Finish(why); }
  void OnDone() override { delete this; }
};

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

NodeServiceImpl::NodeServiceImpl(NodeOptions options)
    : slot_(std::move(options)),
      placer_(slot_, [this] { return cluster_key_.load(); }),
      copier_(slot_, [this] { return cluster_key_.load(); }),
      editor_(slot_) {}

grpc::Status NodeServiceImpl::Admit(const grpc::ServerContextBase& ctx, const char* what) const {
  return CheckCaller(ctx, slot_.options().token, /*certificate_suffices=*/true,
                     absl::StrCat(what, " (slot ", slot_.slot(), ")"));
}

grpc::Status NodeServiceImpl::Configure(grpc::ServerContext* ctx, const wire::NodeConfig* in,
                                        wire::Empty*) {
  if (grpc::Status st = Admit(*ctx, "configure"); !st.ok()) return st;
  // A node that just registered may hear from the coordinator before its
  // reply (with the key) has reached the registrar: wait for it, bounded.
  for (int i = 0; i < 200 && cluster_key_.load() == 0 && !ctx->IsCancelled(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  if (grpc::Status st = CheckClusterKey(*ctx, cluster_key_.load(), "configure"); !st.ok())
    return st;
  return ConfigureSlot(*in);
}

grpc::Status NodeServiceImpl::ConfigureSlot(const wire::NodeConfig& config) {
  return ToGrpc(slot_.Configure(config));
}

grpc::Status NodeServiceImpl::Place(grpc::ServerContext* context,
                                    grpc::ServerReader<wire::ElementBatch>* reader,
                                    wire::PlaceReply* reply) {
  if (grpc::Status st = Admit(*context, "place"); !st.ok()) return st;
  if (grpc::Status st = CheckClusterKey(*context, cluster_key_.load(), "place"); !st.ok())
    return st;
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status st =
      ToGrpc(placer_.Place([reader](wire::ElementBatch* msg) { return reader->Read(msg); },
                           [context] { return context->IsCancelled(); }, *reply));
  metrics_.Step("place", st, SecondsSince(t0));
  return st;
}

grpc::Status NodeServiceImpl::TakeCopies(grpc::ServerContext* context,
                                         grpc::ServerReader<wire::CopyBatch>* reader,
                                         wire::CopyReply* reply) {
  if (grpc::Status st = Admit(*context, "copies"); !st.ok()) return st;
  if (grpc::Status st = CheckClusterKey(*context, cluster_key_.load(), "copies"); !st.ok())
    return st;
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status st =
      ToGrpc(copier_.Take([reader](wire::CopyBatch* msg) { return reader->Read(msg); }, *reply));
  metrics_.Step("copies", st, SecondsSince(t0));
  return st;
}

grpc::Status NodeServiceImpl::ReadSet(grpc::ServerContext* context, const wire::SetRequest* request,
                                      grpc::ServerWriter<wire::CopyBatch>* writer) {
  if (grpc::Status st = Admit(*context, "read set"); !st.ok()) return st;
  if (grpc::Status st = CheckClusterKey(*context, cluster_key_.load(), "read set"); !st.ok())
    return st;
  return ToGrpc(copier_.ReadSet(request->revision(),
                                [writer](wire::CopyBatch b) { return writer->Write(b); }));
}

grpc::Status NodeServiceImpl::NeedTextures(grpc::ServerContext* ctx,
                                           const wire::TextureQuery* query,
                                           wire::TextureNeeds* needs) {
  if (grpc::Status st = Admit(*ctx, "need textures"); !st.ok()) return st;
  if (grpc::Status st = CheckClusterKey(*ctx, cluster_key_.load(), "need textures"); !st.ok())
    return st;
  auto missing = slot_.NeedTextures(query->scene_version());
  if (!missing.ok()) return ToGrpc(missing.status());
  for (uint32_t k : *missing) needs->add_missing(k);
  needs->set_held(slot_.textures().held());
  needs->set_held_bytes(slot_.textures().bytes());
  return grpc::Status::OK;
}

grpc::Status NodeServiceImpl::PutTextures(grpc::ServerContext* ctx,
                                          grpc::ServerReader<wire::TextureChunk>* reader,
                                          wire::TextureNeeds* needs) {
  if (grpc::Status st = Admit(*ctx, "put textures"); !st.ok()) return st;
  if (grpc::Status st = CheckClusterKey(*ctx, cluster_key_.load(), "put textures"); !st.ok())
    return st;
  const std::string where = absl::StrCat("slot ", slot_.slot(), ": put textures: ");
  auto bad = [&](const std::string& what) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, where + what);
  };
  SlotTextures& held = slot_.textures();
  // The texture being assembled: only one the slot said it lacks is
  // allocated, so a caller cannot make a slot hold what it does not use.
  uint32_t id = 0;
  std::shared_ptr<Texture> open;
  wire::TextureChunk chunk;
  while (reader->Read(&chunk)) {
    const std::string of = absl::StrCat("texture ", chunk.id(), ": ");
    if (chunk.offset() == 0) {
      if (open) return bad(absl::StrCat("texture ", id, ": cut short"));
      if (!held.Wanted(chunk.id())) return bad(of + "not one this slot's elements use and lack");
      auto t = std::make_shared<Texture>();
      t->name = absl::StrCat("texture ", chunk.id());
      t->width = chunk.width();
      t->height = chunk.height();
      if (chunk.wrap_u() < 0 || chunk.wrap_u() > wire::WRAP_MIRRORED_REPEAT || chunk.wrap_v() < 0 ||
          chunk.wrap_v() > wire::WRAP_MIRRORED_REPEAT)
        return bad(of + "unknown wrap mode");
      t->wrap_u = static_cast<TextureWrap>(chunk.wrap_u());
      t->wrap_v = static_cast<TextureWrap>(chunk.wrap_v());
      if (t->width < 1 || t->height < 1 ||
          static_cast<uint64_t>(t->width) * t->height > kMaxTextureTexels)
        return bad(absl::StrCat(of, t->width, " x ", t->height, " texels; 1 to ", kMaxTextureTexels,
                                " are allowed"));
      t->texels.reserve(static_cast<size_t>(t->width) * t->height * 3);
      id = chunk.id();
      open = std::move(t);
    } else if (!open || chunk.id() != id || chunk.offset() != open->texels.size()) {
      return bad(of + absl::StrCat("piece at ", chunk.offset(), " out of order"));
    }
    const size_t total = static_cast<size_t>(open->width) * open->height * 3;
    if (chunk.texels().size() > total - open->texels.size())
      return bad(of + absl::StrCat("more than its ", total, " bytes of texels"));
    open->texels.insert(open->texels.end(), chunk.texels().begin(), chunk.texels().end());
    if (open->texels.size() == total) {
      if (absl::Status st = held.Put(id, std::move(open)); !st.ok())
        return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                            where + std::string(st.message()));
      open.reset();
    }
  }
  if (open) return bad(absl::StrCat("texture ", id, ": cut short"));
  needs->set_held(held.held());
  needs->set_held_bytes(held.bytes());
  return grpc::Status::OK;
}

grpc::Status NodeServiceImpl::StartFrame(grpc::ServerContext* ctx, const wire::FrameSetup* setup,
                                         wire::Empty*) {
  if (grpc::Status st = Admit(*ctx, "start frame"); !st.ok()) return st;
  return ToGrpc(slot_.StartFrame(*setup));
}

grpc::Status NodeServiceImpl::Poll(grpc::ServerContext* ctx, const wire::FrameQuery* query,
                                   wire::FrameState* state) {
  if (grpc::Status st = Admit(*ctx, "poll"); !st.ok()) return st;
  auto f = slot_.Frame(query->frame());
  if (!f.ok()) return ToGrpc(f.status());
  const FrameTracer::State st = (*f)->Poll(query->cluster_in_flight());
  state->set_frame((*f)->id());
  state->set_handled(st.handled);
  state->set_sent(st.sent);
  state->set_issuing_done(st.issuing_done);
  state->set_pixels_issued(st.pixels_issued);
  state->set_rays_traced(st.rays_traced);
  if (!st.error.ok()) state->set_error(std::string(st.error.message()));
  return grpc::Status::OK;
}

grpc::Status NodeServiceImpl::CollectFrame(grpc::ServerContext* ctx, const wire::FrameQuery* query,
                                           grpc::ServerWriter<wire::FrameOutput>* writer) {
  if (grpc::Status st = Admit(*ctx, "collect frame"); !st.ok()) return st;
  auto frame = slot_.Frame(query->frame());
  if (!frame.ok()) return ToGrpc(frame.status());
  const std::shared_ptr<FrameTracer>& f = *frame;
  SlotHost::CloseFrame(f);
  metrics_.Frame(f->counters(), f->traffic(), f->seconds(), f->error());
  if (absl::Status st = f->error(); !st.ok()) return ToGrpc(st);
  // Sending the film is the slot's work too.
  SlotCounters counters = f->counters();
  const double cpu_from = ThreadCpuSeconds();
  bool ok = true;
  f->film().ForEachTile([&](const Film::TileView& tile) {
    if (!ok) return;
    wire::FrameOutput out;
    ToWire(tile, *out.mutable_tile());
    ok = writer->Write(out);
  });
  wire::FrameOutput out;
  wire::NodeFrameStats& stats = *out.mutable_stats();
  stats.set_slot(f->slot());
  stats.set_first_pixel_seconds(f->first_pixel_seconds());
  counters.slot_cpu_seconds += ThreadCpuSeconds() - cpu_from;
  ToWire(counters, *stats.mutable_counters());
  const std::vector<LinkTraffic> traffic = f->traffic();
  for (size_t to = 0; to < traffic.size(); ++to)
    if (!traffic[to].Empty())
      ToWire(f->slot(), static_cast<Slot>(to), traffic[to], *stats.add_links());
  if (ok) writer->Write(out);
  return grpc::Status::OK;
}

grpc::Status NodeServiceImpl::AbortFrame(grpc::ServerContext* ctx, const wire::FrameQuery* query,
                                         wire::Empty*) {
  if (grpc::Status st = Admit(*ctx, "abort frame"); !st.ok()) return st;
  slot_.AbortFrame(query->frame());
  return grpc::Status::OK;
}

grpc::Status NodeServiceImpl::GetStatus(grpc::ServerContext* ctx, const wire::Empty*,
                                        wire::NodeStatus* status) {
  if (grpc::Status st = Admit(*ctx, "status"); !st.ok()) return st;
  // Read before the slot's lock: the tracers take it.
  slot_.FillStatus(RecentProcessMemory(), *status);
  return grpc::Status::OK;
}

grpc::Status NodeServiceImpl::Inspect(grpc::ServerContext* ctx, const wire::Empty* empty,
                                      wire::NodeStatus* status) {
  if (grpc::Status st = GetStatus(ctx, empty, status); !st.ok()) return st;
  slot_.FillInspection(*status);
  return grpc::Status::OK;
}

grpc::Status NodeServiceImpl::Edit(grpc::ServerContext* caller, const wire::EditBatch* in,
                                   wire::EditReply* reply) {
  if (grpc::Status st = Admit(*caller, "edit"); !st.ok()) return st;
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status st = ToGrpc(editor_.Edit(*in, *reply));
  metrics_.Step("edit", st, SecondsSince(t0));
  return st;
}

grpc::Status NodeServiceImpl::Extreme(grpc::ServerContext* caller, const wire::ExtremeRequest* q,
                                      wire::ExtremeReply* reply) {
  if (grpc::Status st = Admit(*caller, "extreme"); !st.ok()) return st;
  return ToGrpc(editor_.Extreme(*q, *reply));
}

grpc::ServerReadReactor<wire::RayBatch>* NodeServiceImpl::Exchange(grpc::CallbackServerContext* ctx,
                                                                   wire::ExchangeSummary* summary) {
  if (grpc::Status st = Admit(*ctx, "exchange"); !st.ok()) return new RefusedStream(st);
  std::shared_ptr<FrameTracer> f = slot_.RunningFrame();
  if (!f)
    return new RefusedStream(
        grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "exchange: no frame is running here"));
  // The stream holds the frame; closing the frame resumes a paused one.
  return f->NewReader(summary, f);
}

}  // namespace treeray

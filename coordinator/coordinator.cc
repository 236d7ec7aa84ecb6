#include "coordinator/coordinator.h"

#include "absl/strings/str_cat.h"
#include "common/log_line.h"
#include "common/status_macros.h"
#include "common/tree_slots.h"

namespace treeray {

Coordinator::Coordinator(CoordinatorOptions options)
    : options_(std::move(options)),
      cluster_key_(RandomKey()),
      activity_(options_.keep_latest_image),
      members_(options_),
      placement_(options_, cluster_key_, members_, scene_, activity_),
      frames_(options_, members_, scene_, placement_),
      edits_(options_, members_, scene_) {}

void Coordinator::LoadScene(Scene scene, std::optional<Vec3> origin) {
  scene_.Load(SceneSource::FromScene(std::move(scene), origin));
}

absl::StatusOr<FrameResult> Coordinator::RenderFrame(const FrameRequest& request) {
  absl::MutexLock frame_lock(&frame_mu_);
  const auto t0 = Clock::now();
  FrameRequest recorded = request;
  // The web view's copy: the image itself, or a preview filled from the
  // pixels as they pass and shown at each tile's and pass's end.
  auto show = [this](const PassImage& p) {
    if (p.image != nullptr)
      activity_.RecordImage(*p.image, p.pass, p.passes);
    else
      activity_.ShowPreview(p.pass, p.passes);
  };
  recorded.on_pass = [&request, show](const PassImage& p) {
    show(p);
    if (request.on_pass) request.on_pass(p);
  };
  recorded.on_tile = [&request, show](const PassImage& p) {
    show(p);
    if (request.on_tile) request.on_tile(p);
  };
  if (request.on_pixels)
    recorded.on_pixels = [this, &request](const PixelSpan& p) {
      activity_.RecordPixels(p);
      request.on_pixels(p);
    };
  if (request.on_rows)
    recorded.on_rows = [this, &request](const ImageRows& rows) {
      activity_.RecordRows(rows);
      return request.on_rows(rows);
    };
  auto result = frames_.Render(recorded, layout_);
  if (result.ok() && request.balance_work) {
    const std::vector<Member> members = members_.Members();  // holds the stubs
    std::vector<wire::NodeService::Stub*> stubs;
    for (const Member& m : members) stubs.push_back(m.stub.get());
    // The frame stands either way: a placement that failed is redone by
    // the next frame.
    if (absl::StatusOr<bool> placed = placement_.BalanceWork(result->stats, stubs, layout_);
        placed.ok())
      result->placed_by_work = *placed;
    else
      LogF("treeray-coordinator", "work balance: %s\n",
           std::string(placed.status().message()).c_str());
  }
  activity_.Record("frame", result.status(), SecondsSince(t0), result.ok() ? &*result : nullptr);
  if (result.ok() && request.passes == 1 && request.tiles == 1 && !request.on_rows)
    activity_.RecordImage(result->image, 1, 1);
  return result;
}

absl::Status Coordinator::Place() {
  absl::MutexLock frame_lock(&frame_mu_);
  TR_RETURN_IF_ERROR(placement_.CheckReady());
  const uint64_t version = scene_.version();
  const std::vector<Member> members = members_.Members();  // holds the stubs
  std::vector<wire::NodeService::Stub*> stubs;
  bool need_place = false;
  for (const Member& m : members) {
    stubs.push_back(m.stub.get());
    need_place |= m.placed_version != version;
  }
  return placement_.EnsurePlaced(stubs, need_place, layout_);
}

absl::StatusOr<wire::EditSummary> Coordinator::Edit(const std::string& edits_json,
                                                    std::map<std::string, std::string> files) {
  absl::MutexLock frame_lock(&frame_mu_);  // an edit during a frame waits for it
  const auto t0 = Clock::now();
  auto summary = edits_.Apply(edits_json, std::move(files), layout_);
  activity_.Record("edit", summary.status(), SecondsSince(t0));
  return summary;
}

absl::StatusOr<std::vector<wire::NodeStatus>> Coordinator::InspectSlots() {
  absl::MutexLock frame_lock(&frame_mu_);
  std::vector<std::shared_ptr<wire::NodeService::Stub>> held;
  for (const Member& m : members_.Members()) held.push_back(m.stub);
  std::vector<wire::NodeStatus> out(held.size());
  for (size_t i = 0; i < held.size(); ++i) {
    const Slot k = static_cast<Slot>(i + 1);
    if (!held[i])
      return absl::UnavailableError(
          absl::StrCat("inspect: ", members_.Where(k), " is not registered"));
    auto ctx = CallContext(absl::Seconds(30));
    const grpc::Status st = held[i]->Inspect(ctx.get(), wire::Empty(), &out[i]);
    if (!st.ok()) return members_.NodeError(k, "inspect", st);
  }
  return out;
}

uint64_t Coordinator::CopiesRevision() {
  absl::MutexLock frame_lock(&frame_mu_);
  return layout_.copies_revision == layout_.revision ? layout_.copies_revision : 0;
}

uint64_t Coordinator::element_count() const {
  const HeldScene::Snapshot held = scene_.Get();
  return held.source ? held.source->element_count() : 0;
}

wire::ClusterStatus Coordinator::Status() {
  wire::ClusterStatus out;
  const std::vector<Member> members = members_.Members();
  const HeldScene::Snapshot held = scene_.Get();
  out.set_slot_count(static_cast<uint32_t>(members.size()));
  out.set_scene_loaded(held.source != nullptr);
  out.set_elements(held.source ? held.source->element_count() : 0);
  const absl::Time now = absl::Now();
  for (const std::string& a : members_.LiveSpares()) out.add_spares(a);
  uint32_t registered = 0;
  for (size_t i = 0; i < members.size(); ++i) {
    const Slot k = static_cast<Slot>(i + 1);
    wire::SlotHealth& h = *out.add_slots();
    h.set_slot(k);
    h.set_code(PathCode(k));
    h.set_address(members[i].address);
    h.set_memory_bytes(members[i].memory_bytes);
    if (members[i].address.empty()) {
      h.set_health("missing");
      continue;
    }
    ++registered;
    wire::NodeStatus st;
    auto ctx = CallContext(absl::Seconds(1));
    const grpc::Status rpc = members[i].stub->GetStatus(ctx.get(), wire::Empty(), &st);
    if (!rpc.ok()) {
      h.set_health(absl::StrCat("unreachable: ", rpc.error_message()));
      continue;
    }
    h.set_elements(st.elements());
    h.set_fill(st.capacity() > 0 ? static_cast<double>(st.elements()) / st.capacity() : 0);
    h.set_rays_handled(st.rays_handled());
    h.set_resident_bytes(st.resident_bytes());
    h.set_heap_in_use_bytes(st.heap_in_use_bytes());
    h.set_texture_bytes(st.texture_bytes());
    // Answering but not registering: it would not find the coordinator
    // again (a wrong --coordinator after a move, say).
    const absl::Duration quiet = now - members[i].last_seen;  // since its last heartbeat
    h.set_health(quiet > options_.heartbeat_timeout
                     ? absl::StrCat("no heartbeat for ", absl::ToInt64Seconds(quiet), " s")
                     : std::string("ok"));
  }
  out.set_registered(registered);
  return out;
}

}  // namespace treeray

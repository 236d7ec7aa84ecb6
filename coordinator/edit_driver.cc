#include "coordinator/edit_driver.h"

#include <atomic>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "cluster/scene_wire.h"
#include "common/log_line.h"
#include "common/status_macros.h"
#include "coordinator/node_calls.h"

namespace treeray {
namespace {

// An edit bigger than this goes as a placement: one message down the
// tree per edit, and past this a whole placement is the cheaper path.
constexpr size_t kMaxEditElements = 200000;

}  // namespace

absl::Status EditDriver::AdoptFiles(const SceneSource& source,
                                    std::map<std::string, std::string>& files) {
  if (files.empty()) return absl::OkStatus();
  TR_ASSIGN_OR_RETURN(const std::filesystem::path dir, source.WorkDir());
  static std::atomic<uint64_t> serial{0};
  for (auto& [name, path] : files) {
    const std::filesystem::path to =
        dir /
        absl::StrCat("e", serial.fetch_add(1), std::filesystem::path(name).extension().string());
    std::error_code ec;
    std::filesystem::rename(path, to, ec);
    if (ec) std::filesystem::copy_file(path, to, ec);
    if (ec)
      return absl::InternalError(
          absl::StrCat("edit: cannot keep the mesh file ", name, ": ", ec.message()));
    path = to.string();
  }
  return absl::OkStatus();
}

void EditDriver::Commit(const SceneEdit& change, bool replace, const std::string& why,
                        double seconds, wire::EditSummary& summary) {
  scene_.Commit(change.next, replace);
  if (replace) {
    summary.set_replaced(true);
    summary.set_why_replaced(why);
  }
  summary.set_seconds(seconds);
  if (options_.log)
    LogF("treeray-coordinator", "edit: %d operations, %zu elements out, %zu in%s%s\n",
         change.operations, change.removals.size(), change.inserts.size(),
         replace ? "; placed again: " : "", why.c_str());
}

wire::EditBatch EditDriver::BatchFor(const SceneEdit& change, uint64_t edit_key) {
  wire::EditBatch batch;
  for (const auto& [id, box] : change.removals) {
    wire::ElementRemoval& r = *batch.add_removals();
    r.set_id(id);
    ToWire(box, *r.mutable_box());
  }
  ElementBatchWriter inserts;
  for (const auto& [id, e] : change.inserts) inserts.Add(id, e);
  *batch.mutable_inserts() = inserts.Take();
  ElementBatchWriter moved;
  for (const SceneEdit::Move& m : change.moves) {
    wire::ElementRemoval& r = *batch.add_move_from();
    r.set_id(m.from);
    ToWire(m.box, *r.mutable_box());
    moved.Add(m.to, m.element);
  }
  *batch.mutable_moved() = moved.Take();
  for (const IdRange& r : change.renumber) {
    wire::IdRange& w = *batch.add_renumber();
    w.set_first(r.first);
    w.set_count(r.count);
    w.set_to(r.to);
  }
  batch.set_element_count(static_cast<uint32_t>(change.next->element_count()));
  if (change.lights_changed) {
    batch.set_set_lights(true);
    for (const Light& l : change.next->scene().lights) ToWire(l, *batch.add_lights());
  }
  batch.set_everywhere(!change.renumber.empty() || change.lights_changed);
  batch.set_edit_key(edit_key);
  return batch;
}

absl::Status EditDriver::SendToTree(wire::NodeService::Stub& root, const wire::EditBatch& batch,
                                    TreeLayout& layout, wire::EditSummary& summary,
                                    std::string* replace_why) {
  wire::EditReply reply;
  auto ctx = CallContext(absl::Minutes(10));
  const grpc::Status st = root.Edit(ctx.get(), batch, &reply);
  if (!st.ok()) {
    *replace_why = "a node failed to apply it";
    const absl::Status err = members_.NodeError(1, "edit", st);
    return absl::Status(
        err.code(),
        absl::StrCat(err.message(),
                     " (the edit is kept: the scene is placed again at the next frame)"));
  }
  if (reply.not_found_size() > 0) {
    *replace_why = "the tree lacked an element";
    return absl::InternalError(absl::StrCat(
        "edit: no slot holds element ", reply.not_found(0), " (", reply.not_found_size(),
        " removals not found; the scene is placed again at the next frame)"));
  }
  // A summary that does not parse leaves the slot's layout as it was.
  for (const wire::SlotSummary& s : reply.slots()) (void)layout.Update(s, options_.nodes);
  summary.set_transfers(reply.transfers());
  summary.set_slots_rebuilt(reply.rebuilt());
  summary.set_elements_built(reply.built());
  return absl::OkStatus();
}

absl::StatusOr<wire::EditSummary> EditDriver::Apply(const std::string& edits_json,
                                                    std::map<std::string, std::string> files,
                                                    TreeLayout& layout) {
  const auto t0 = Clock::now();
  const HeldScene::Snapshot held = scene_.Get();
  if (!held.source) return absl::FailedPreconditionError("edit: no scene is loaded");
  const std::vector<Member> members = members_.Members();
  bool placed = true;
  for (const Member& m : members) placed &= m.stub != nullptr && m.placed_version == held.version;
  const std::shared_ptr<wire::NodeService::Stub> root = members.empty() ? nullptr : members[0].stub;
  TR_RETURN_IF_ERROR(AdoptFiles(*held.source, files));
  TR_ASSIGN_OR_RETURN(SceneEdit change, held.source->Edit(edits_json, files));
  wire::EditSummary summary;
  summary.set_operations(static_cast<uint32_t>(change.operations));
  summary.set_objects_changed(static_cast<uint32_t>(change.objects_changed));
  summary.set_elements_removed(change.removals.size() + change.moves.size());
  summary.set_elements_inserted(change.inserts.size() + change.moves.size());
  summary.set_elements(change.next->element_count());
  auto commit = [&](bool replace, const std::string& why) {
    Commit(change, replace, why, SecondsSince(t0), summary);
  };
  // Nodes that hold no tree yet get the edited scene placed at the next frame.
  if (!placed || !root) {
    commit(false, "");
    return summary;
  }
  if (change.next->ray_reach() > layout.configured_reach) {
    commit(true, "the scene now reaches beyond the float margins the nodes were set up with");
    return summary;
  }
  const size_t changed = change.removals.size() + change.inserts.size() + 2 * change.moves.size();
  if (changed > kMaxEditElements) {
    commit(true, absl::StrCat("the edit changes ", changed, " elements (more than ",
                              kMaxEditElements, ")"));
    return summary;
  }
  const bool touches_tree = changed > 0 || !change.renumber.empty() || change.lights_changed;
  if (touches_tree) {
    std::string why;
    const absl::Status sent =
        SendToTree(*root, BatchFor(change, layout.edit_key), layout, summary, &why);
    if (!sent.ok()) {
      commit(true, why);
      return sent;
    }
  }
  commit(false, "");
  return summary;
}

}  // namespace treeray

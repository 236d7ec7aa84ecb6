#include "node/slot_editor.h"

#include <malloc.h>

#include <chrono>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "cluster/grpc_status.h"
#include "cluster/scene_wire.h"
#include "cluster/share_bytes.h"
#include "common/interval_rules.h"
#include "common/status_macros.h"
#include "node/slot_edit.h"

namespace treeray {
namespace {

// What an edit built: slots whose geometry changed, and the elements
// those builds put into a BVH (only what changed, mostly).
struct Rebuilds {
  uint32_t slots = 0;
  uint64_t elements = 0;
  template <typename Reply>
  void AddFrom(const Reply& r) {
    slots += r.rebuilt();
    elements += r.built();
  }
  template <typename Reply>
  void AddTo(Reply& r) const {
    r.set_rebuilt(r.rebuilt() + slots);
    r.set_built(r.built() + elements);
  }
};

void Summarize(const SlotState& state, wire::SlotSummary& out) {
  out.set_slot(state.slot());
  ToWire(state.size() > 0 ? state.CBox() : Box(), *out.mutable_c_box());
  ToWire(state.SubtreeBox(), *out.mutable_subtree_box());
  out.set_elements(state.size());
  out.set_subtree_elements(state.SubtreeCount());
}

// An edit's next step at the slot takes about `per_element` bytes for each
// of `elements` more than the node holds now (what the slot had before
// the edit stays alive until it ends). It goes ahead only where --memory
// leaves that much; a refusal fails the edit, which the coordinator then
// places again, whole, under the same caps.
absl::Status CheckRoom(SlotHost& slot, const std::string& where, const char* step,
                       uint64_t per_element, uint64_t elements) {
  const uint64_t memory = slot.memory_bytes(), used = slot.UsedBytes();
  const uint64_t has = memory > used ? memory - used : 0;
  const uint64_t need = per_element * elements;
  if (need <= has) return absl::OkStatus();
  return absl::ResourceExhaustedError(
      absl::StrCat(where, "does not fit: ", step, " needs about ", need, " bytes (", per_element,
                   " for each of ", elements, " elements), and --memory ", memory, " leaves ", has,
                   " over what the node holds now: ", need - has, " bytes short"));
}

// The slot's geometry after `edit` (SlotGeometry::Edited over its store now).
absl::StatusOr<std::shared_ptr<const SlotGeometry>> BuildFor(SlotHost& slot,
                                                             const SlotHost::EditHold& hold,
                                                             const SlotEdit& edit) {
  TR_RETURN_IF_ERROR(CheckRoom(slot, hold.where, "building its geometry again",
                               kKeptBytesPerElement, hold.state->size()));
  const std::shared_ptr<const SlotHost::Config>& cfg =
      hold.new_config ? hold.new_config : hold.config;
  const ShadingContext shading{&cfg->materials, &cfg->lights, RenderSettings{}};
  absl::StatusOr<std::unique_ptr<SlotGeometry>> made;
  if (hold.geometry != nullptr) {
    made = SlotGeometry::Edited(*hold.geometry, edit.gone(), edit.Store(), shading);
  } else {
    auto device = slot.Device();
    if (!device.ok()) return device.status();
    made = SlotGeometry::Create(*device, edit.Store(), shading, cfg->ray_reach);
  }
  if (!made.ok()) return made.status();
  return std::shared_ptr<const SlotGeometry>(*std::move(made));
}

// Gives the memory an edit freed back to the system when it ends: the
// slot's store and BVH are made again and the ones before freed, and
// glibc keeps what each thread's arena freed unless told (a node's
// resident set would grow with every edit).
struct TrimWhenDone {
  bool trim = false;
  ~TrimWhenDone() {
    if (trim) malloc_trim(0);
  }
};

// An edit's (or extreme query's) hold on the slot from start to end: one
// at a time, the slot's state taken out, and put back by Finish with the
// geometry built again when the elements changed. Everything of the edit
// is gone before the memory is trimmed, and that before the lock goes.
class EditScope {
 public:
  EditScope(SlotHost& slot, const char* step, uint64_t key)
      : slot_(slot), serial_(&slot.edit_mu()) {
    auto held = slot.HoldForEdit(step, key);
    if (!held.ok()) {
      status_ = held.status();
      return;
    }
    hold_.emplace(*std::move(held));
    const size_t fills = SlotEdit::Fills(*hold_->state, hold_->geometry.get());
    status_ =
        CheckRoom(slot, hold_->where, "filling its interval state", kStateBytesPerElement, fills);
    if (!status_.ok()) {
      (void)slot.ReleaseEdit(*hold_, hold_->geometry, /*changed=*/false);  // as it was
      hold_.reset();
      return;
    }
    edit_.emplace(*hold_->state, hold_->geometry);
  }
  // Not OK when the slot could not be held (nothing else may be used).
  const absl::Status& status() const { return status_; }
  SlotHost::EditHold& hold() { return *hold_; }
  SlotEdit& edit() { return *edit_; }
  Rebuilds& rebuilt() { return rebuilt_; }

  // Ends the edit with `st`: the state goes back, with the geometry
  // `prebuilt` (when it was built at change count `prebuilt_at`) or built
  // here; `reply` gets what was rebuilt and, when `own`, this slot's summary.
  template <typename Reply>
  absl::Status Finish(absl::Status st, Reply& reply, bool own,
                      absl::StatusOr<std::shared_ptr<const SlotGeometry>> prebuilt = nullptr,
                      uint64_t prebuilt_at = 0) {
    // The summary is read before the state goes back (a Configure may
    // replace it the moment it is back).
    wire::SlotSummary summary;
    Summarize(*hold_->state, summary);
    absl::Status released = Release(std::move(prebuilt), prebuilt_at);
    trim_.trim = edit_->changed();
    if (st.ok()) st = released;
    if (!st.ok()) return st;
    rebuilt_.AddTo(reply);
    if (own) *reply.add_slots() = std::move(summary);
    return absl::OkStatus();
  }

 private:
  absl::Status Release(absl::StatusOr<std::shared_ptr<const SlotGeometry>> prebuilt,
                       uint64_t prebuilt_at) {
    std::shared_ptr<const SlotGeometry> geometry = hold_->geometry;
    absl::Status built;
    if (edit_->changed()) {
      // Only a slot whose elements changed builds its geometry again.
      if (!prebuilt.ok() || *prebuilt == nullptr || prebuilt_at != edit_->changes())
        prebuilt = BuildFor(slot_, *hold_, *edit_);
      if (prebuilt.ok()) {
        geometry = *std::move(prebuilt);
        ++rebuilt_.slots;
        rebuilt_.elements += geometry->intersector().built();
      }
      built = prebuilt.status();
    }
    if (absl::Status st = slot_.ReleaseEdit(*hold_, std::move(geometry), edit_->changed());
        !st.ok())
      return st;
    return built.ok() ? absl::OkStatus()
                      : absl::InternalError(hold_->where + std::string(built.message()));
  }

  SlotHost& slot_;
  absl::MutexLock serial_;
  TrimWhenDone trim_;
  absl::Status status_;
  std::optional<SlotHost::EditHold> hold_;
  std::optional<SlotEdit> edit_;
  Rebuilds rebuilt_;
};

// After an element left the C area of `s`: pulls the extreme element of a
// child's subtree up while a rule fails (IntervalTree::Repair across
// nodes). Summaries of the slots changed below go to `slots`.
absl::Status RepairRules(SlotHost& slot, const SlotHost::Config& cfg, SlotState& s, SlotEdit& edit,
                         google::protobuf::RepeatedPtrField<wire::SlotSummary>* slots,
                         uint64_t* transfers, Rebuilds* rebuilt) {
  // As IntervalTree::Repair: only a shrinking C breaks a rule (C.lo at or
  // past R.lo, C.hi at or below L.hi), and an empty C over a non-empty
  // subtree is refilled; each time the element that defines R.lo (or
  // L.hi) comes up from the child's subtree, which leaves this slot's
  // subtree, and so everything above it, unchanged.
  while (const std::optional<int> pull = s.RepairSide()) {
    const int side = *pull;
    const Slot child = side == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
    wire::NodeService::Stub* stub = slot.Peer(child);
    if (stub == nullptr)
      return absl::FailedPreconditionError(absl::StrCat("no channel to slot ", child));
    wire::ExtremeRequest q;
    q.set_axis(static_cast<uint32_t>(s.axis()));
    q.set_least_lo(side == kRightSide);
    q.set_take(true);
    q.set_edit_key(cfg.edit_key);
    wire::ExtremeReply got;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
    const grpc::Status st = stub->Extreme(&ctx, q, &got);
    if (!st.ok())
      return absl::Status(ToAbsl(st).code(),
                          absl::StrCat("slot ", child, " at ", cfg.peers[child - 1],
                                       ": repair: ", st.error_message()));
    for (const wire::SlotSummary& sum : got.slots()) {
      *slots->Add() = sum;
      if (sum.slot() != child) continue;
      auto box = FromWire(sum.subtree_box(), "subtree_box");
      if (!box.ok()) return box.status();
      s.SetChildSummary(side, *box, sum.subtree_elements());
    }
    *transfers += got.transfers();
    rebuilt->AddFrom(got);
    if (!got.found()) return absl::OkStatus();
    absl::Status added = DecodeElements(got.element(), kNoElement, cfg.materials.size(),
                                        [&](ElementId id, const Element& e, absl::string_view) {
                                          edit.Add(id, e);
                                          return absl::OkStatus();
                                        });
    if (!added.ok()) return added;
    ++*transfers;
  }
  return absl::OkStatus();
}

// What every step of an edit at this slot works on: the slot, its hold,
// and what the scope made of it.
struct EditParts {
  EditParts(SlotHost& slot, EditScope& scope)
      : slot(slot),
        hold(scope.hold()),
        cfg(*hold.config),
        state(*hold.state),
        edit(scope.edit()),
        rebuilt(scope.rebuilt()) {}
  SlotHost& slot;
  SlotHost::EditHold& hold;
  const SlotHost::Config& cfg;
  SlotState& state;
  SlotEdit& edit;
  Rebuilds& rebuilt;
};

// One Edit call at this slot, step by step: 1 what leaves, 1b what
// changes shape, 2 the renumbering, 3 the configuration, 4 what enters,
// 5 balancing, 6 the children's shares (while this slot builds), 7 the
// rules repaired.
struct EditRun : EditParts {
  EditRun(SlotHost& slot, EditScope& scope, const wire::EditBatch* in, wire::EditReply* reply)
      : EditParts(slot, scope), in(in), reply(reply) {}
  ~EditRun() {
    if (builder.joinable()) builder.join();
  }

  absl::Status Run() {
    if (in->element_count() == 0 && (in->inserts().count() > 0 || in->renumber_size() > 0))
      return bad("element_count is 0");
    for (absl::Status (EditRun::*step)() :
         {&EditRun::Removals, &EditRun::Moves, &EditRun::Renumber, &EditRun::Reconfigure,
          &EditRun::Insert, &EditRun::Balance, &EditRun::EditChildren, &EditRun::Repair})
      if (absl::Status st = (this->*step)(); !st.ok()) return st;
    return absl::OkStatus();
  }
  absl::Status bad(const std::string& what) const {
    return absl::InvalidArgumentError(hold.where + what);
  }
  absl::Status Removals();
  absl::Status Moves();
  absl::Status Renumber();
  absl::Status Reconfigure();
  absl::Status Insert();
  absl::Status Balance();
  absl::Status EditChildren();
  absl::Status Repair();

  const wire::EditBatch* in;
  wire::EditReply* reply;
  wire::EditBatch down[2];                           // what goes on to each child
  absl::flat_hash_map<ElementId, int> asked;         // removal -> children asked
  std::vector<std::pair<ElementId, Element>> moved;  // new id, element: for C after renumbering
  ElementBatchWriter out[2];                         // balancing's moves down
  uint64_t transfers = 0;
  // The geometry built beside the children's edits (step 6).
  absl::StatusOr<std::shared_ptr<const SlotGeometry>> prebuilt = nullptr;
  uint64_t prebuilt_at = 0;
  std::thread builder;
};

absl::Status EditRun::Removals() {
  // 1. What leaves: held here, or sent on towards every child whose
  //    interval may hold it (the stored summaries only ever cover more
  //    than the children hold).
  for (const wire::ElementRemoval& r : in->removals()) {
    auto box = FromWire(r.box(), "removals.box");
    if (!box.ok()) return bad(std::string(box.status().message()));
    if (edit.Remove(r.id())) continue;
    const SlotState::Where w = state.MayHold(*box);
    int sent = 0;
    for (int side = 0; side < 2; ++side)
      if ((side == kLeftSide ? w.left : w.right) && state.HasChild(side)) {
        *down[side].add_removals() = r;
        ++sent;
      }
    if (sent == 0)
      reply->add_not_found(r.id());
    else
      asked[r.id()] += sent;
  }
  return absl::OkStatus();
}

absl::Status EditRun::Moves() {
  // 1b. What changes shape in place: kept where it is held, or sent on
  //     towards its holder while this slot's rules hold with the new box
  //     in that child's hull (the child's true hull after the move lies
  //     within); else it enters this C (which breaks no rule here or above:
  //     every slot above checked the same box) and only the removal goes on.
  {
    std::vector<std::pair<ElementId, Element>> news;
    absl::Status decoded = DecodeElements(
        in->moved(), in->element_count() > 0 ? in->element_count() : cfg.element_count,
        cfg.materials.size(), [&](ElementId id, const Element& e, absl::string_view) {
          news.emplace_back(id, e);
          return absl::OkStatus();
        });
    if (!decoded.ok()) return bad(absl::StrCat("moved: ", decoded.message()));
    if (news.size() != static_cast<size_t>(in->move_from_size()))
      return bad("moved and move_from differ in length");
    std::vector<uint32_t> move_down[2];  // indexes into news
    for (size_t i = 0; i < news.size(); ++i) {
      const wire::ElementRemoval& r = in->move_from(static_cast<int>(i));
      auto box = FromWire(r.box(), "move_from.box");
      if (!box.ok()) return bad(std::string(box.status().message()));
      if (edit.Remove(r.id())) {
        moved.push_back(std::move(news[i]));
        continue;
      }
      const SlotState::Where w = state.MayHold(*box);
      const bool left = w.left && state.HasChild(kLeftSide),
                 right = w.right && state.HasChild(kRightSide);
      if (!left && !right) {
        reply->add_not_found(r.id());
        continue;
      }
      int side = left ? kLeftSide : kRightSide;
      bool below = left != right;
      const Box now = PaddedBox(news[i].second.Bounds());
      if (below) {
        Interval l = state.ChildInterval(kLeftSide), rr = state.ChildInterval(kRightSide);
        (side == kLeftSide ? l : rr).Extend(AxisInterval(now, state.axis()));
        below = RulesHold(state.C(), l, rr);
      }
      if (below) {
        // The child's summary covers the new box from here on, so that
        // the next move's check and balancing see it (its reply gives
        // the true hull).
        Box grown = state.ChildBox(side);
        grown.Extend(now);
        state.SetChildSummary(side, grown, state.ChildCount(side));
        move_down[side].push_back(static_cast<uint32_t>(i));
        continue;
      }
      for (int s2 = 0; s2 < 2; ++s2)
        if (s2 == kLeftSide ? left : right) {
          *down[s2].add_removals() = r;
          ++asked[r.id()];
        }
      moved.push_back(std::move(news[i]));
    }
    for (int side = 0; side < 2; ++side) {
      ElementBatchWriter w;
      for (uint32_t i : move_down[side]) {
        *down[side].add_move_from() = in->move_from(static_cast<int>(i));
        w.Add(news[i].first, news[i].second);
        ++asked[in->move_from(static_cast<int>(i)).id()];
      }
      *down[side].mutable_moved() = w.Take();
    }
  }
  return absl::OkStatus();
}

absl::Status EditRun::Renumber() {
  // 2. Kept ids as they are after the edit.
  std::vector<IdRange> ranges;
  for (const wire::IdRange& r : in->renumber()) {
    if (!ranges.empty() && r.first() < ranges.back().first + ranges.back().count)
      return bad("renumber ranges overlap or are out of order");
    if (uint64_t{r.to()} + r.count() > in->element_count())
      return bad("a renumber range ends past element_count");
    ranges.push_back({r.first(), r.count(), r.to()});
  }
  if (absl::Status st = edit.Renumber(ranges); !st.ok())
    return (absl::InternalError(hold.where + std::string(st.message())));
  return absl::OkStatus();
}

absl::Status EditRun::Reconfigure() {
  // 3. New lights, and the scene's element count, in the configuration.
  if (in->set_lights() || in->element_count() != cfg.element_count) {
    auto next = std::make_shared<SlotHost::Config>(cfg);
    if (in->element_count() > 0) next->element_count = in->element_count();
    if (in->set_lights()) {
      next->lights.clear();
      for (int i = 0; i < in->lights_size(); ++i) {
        auto l = FromWire(in->lights(i), i);
        if (!l.ok()) return bad(std::string(l.status().message()));
        next->lights.push_back(*l);
      }
    }
    hold.new_config = std::move(next);
  }
  return absl::OkStatus();
}

absl::Status EditRun::Insert() {
  // 4. What enters: into this slot's C area.
  const uint32_t element_count = in->element_count() > 0 ? in->element_count() : cfg.element_count;
  absl::Status inserted = DecodeElements(
      in->inserts(), element_count, cfg.materials.size(),
      [&](ElementId id, const Element& e, absl::string_view) {
        if (state.BoxOf(id) != nullptr)
          return absl::InvalidArgumentError(absl::StrCat("element ", id, " is already held"));
        edit.Add(id, e);
        return absl::OkStatus();
      });
  if (!inserted.ok()) return bad(absl::StrCat("inserts: ", inserted.message()));
  for (auto& [id, e] : moved) {
    if (state.BoxOf(id) != nullptr)
      return bad(absl::StrCat("moved: element ", id, " is already held"));
    edit.Add(id, e);
  }
  return absl::OkStatus();
}

absl::Status EditRun::Balance() {
  // 5. Balancing, as placement: the slot's extremes towards the less full
  //    child while it holds more than its capacity and a move keeps every rule.
  while (auto m = state.ChooseMove(cfg.capacity)) {
    const Box b = *state.BoxOf(m->id);
    auto e = edit.Take(m->id);
    if (!e.ok()) return (absl::InternalError(hold.where + std::string(e.status().message())));
    Box grown = state.ChildBox(m->side);
    grown.Extend(b);
    state.SetChildSummary(m->side, grown, state.ChildCount(m->side) + 1);
    out[m->side].Add(m->id, *e);
    ++transfers;
  }
  return absl::OkStatus();
}

absl::Status EditRun::EditChildren() {
  // 6. The children's shares, at once, while this slot builds its
  //    intersector over what it holds now (a repair below may change it
  //    again; then it is built once more).
  if (edit.changed()) {
    prebuilt_at = edit.changes();
    builder = std::thread([this] { prebuilt = BuildFor(slot, hold, edit); });
  }
  wire::EditReply answers[2];
  grpc::Status calls[2];
  Slot children[2] = {0, 0};
  std::vector<std::thread> senders;
  for (int side = 0; side < 2; ++side) {
    if (!state.HasChild(side)) continue;
    wire::EditBatch& d = down[side];
    if (d.removals_size() == 0 && d.move_from_size() == 0 && out[side].count() == 0 &&
        !in->everywhere())
      continue;
    *d.mutable_inserts() = out[side].Take();
    *d.mutable_renumber() = in->renumber();
    d.set_element_count(in->element_count());
    d.set_set_lights(in->set_lights());
    *d.mutable_lights() = in->lights();
    d.set_everywhere(in->everywhere());
    d.set_edit_key(in->edit_key());
    children[side] = side == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
    senders.emplace_back([this, &d, &answers, &calls, &children, side] {
      wire::NodeService::Stub* stub = slot.Peer(children[side]);
      if (stub == nullptr) {
        calls[side] = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no channel");
        return;
      }
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(10));
      calls[side] = stub->Edit(&ctx, d, &answers[side]);
    });
  }
  for (std::thread& t : senders) t.join();
  for (int side = 0; side < 2; ++side) {
    if (children[side] == 0) continue;
    const Slot child = children[side];
    if (!calls[side].ok())
      return (absl::Status(ToAbsl(calls[side]).code(),
                           absl::StrCat(hold.where, "slot ", child, " at ", cfg.peers[child - 1],
                                        ": ", calls[side].error_message())));
    for (const wire::SlotSummary& sum : answers[side].slots()) {
      *reply->add_slots() = sum;
      if (sum.slot() != child) continue;
      auto box = FromWire(sum.subtree_box(), "subtree_box");
      if (!box.ok()) return (box.status());
      state.SetChildSummary(side, *box, sum.subtree_elements());
    }
    transfers += answers[side].transfers();
    rebuilt.AddFrom(answers[side]);
    for (uint32_t id : answers[side].not_found())
      if (--asked[id] == 0) reply->add_not_found(id);
  }
  if (builder.joinable()) builder.join();
  return absl::OkStatus();
}

absl::Status EditRun::Repair() {
  // 7. What this slot's removals and balancing took from C.
  absl::Status repaired =
      RepairRules(slot, cfg, state, edit, reply->mutable_slots(), &transfers, &rebuilt);
  reply->set_transfers(transfers);
  if (!repaired.ok())
    return absl::Status(repaired.code(), hold.where + std::string(repaired.message()));
  return absl::OkStatus();
}

// One Extreme call at this slot: the best of its subtree, then taken out
// of wherever it is when asked.
struct ExtremeRun : EditParts {
  ExtremeRun(SlotHost& slot, EditScope& scope, const wire::ExtremeRequest* q,
             wire::ExtremeReply* reply)
      : EditParts(slot, scope), q(q), reply(reply) {}

  // The best of this subtree, pruned by the children's boxes, ties to the
  // lower id (IntervalTree::TakeExtreme).
  absl::Status Find();
  // Takes it out: from here (repairing the rules), or from the child.
  absl::Status Take();

  const wire::ExtremeRequest* q;
  wire::ExtremeReply* reply;
  bool found = false;
  double value = 0;
  ElementId id = kNoElement;
  int where = -1;  // -1 = here, else the child's side
};

absl::Status ExtremeRun::Find() {
  if (q->axis() > 2) return absl::InvalidArgumentError(hold.where + "axis must be 0, 1 or 2");
  const int axis = static_cast<int>(q->axis());
  const bool least = q->least_lo();
  std::optional<TreeElement> own = state.Extreme(axis, least);
  found = own.has_value();
  value = found ? (least ? own->box.lo[axis] : own->box.hi[axis]) : 0;
  id = found ? own->id : kNoElement;
  where = -1;
  for (int side = 0; side < 2; ++side) {
    if (state.ChildCount(side) == 0) continue;
    const Box& cb = state.ChildBox(side);
    const double bound = least ? cb.lo[axis] : cb.hi[axis];
    if (found && (least ? bound > value : bound < value)) continue;
    const Slot child = side == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
    wire::NodeService::Stub* stub = slot.Peer(child);
    if (stub == nullptr)
      return absl::FailedPreconditionError(absl::StrCat(hold.where, "no channel to slot ", child));
    wire::ExtremeRequest peek = *q;
    peek.set_take(false);
    wire::ExtremeReply got;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
    const grpc::Status st = stub->Extreme(&ctx, peek, &got);
    if (!st.ok())
      return absl::Status(ToAbsl(st).code(),
                          absl::StrCat(hold.where, "slot ", child, ": ", st.error_message()));
    if (!got.found()) continue;
    if (!found || (least ? got.value() < value : got.value() > value) ||
        (got.value() == value && got.id() < id)) {
      found = true;
      value = got.value();
      id = got.id();
      where = side;
    }
  }
  return absl::OkStatus();
}

absl::Status ExtremeRun::Take() {
  reply->set_found(found);
  reply->set_value(value);
  reply->set_id(id);
  if (!q->take() || !found) return absl::OkStatus();
  uint64_t transfers = 0;
  if (where < 0) {
    auto e = edit.Take(id);
    if (!e.ok()) return absl::InternalError(hold.where + std::string(e.status().message()));
    ElementBatchWriter w;
    w.Add(id, *e);
    *reply->mutable_element() = w.Take();
    absl::Status repaired =
        RepairRules(slot, cfg, state, edit, reply->mutable_slots(), &transfers, &rebuilt);
    reply->set_transfers(transfers);
    return repaired.ok()
               ? repaired
               : absl::Status(repaired.code(), hold.where + std::string(repaired.message()));
  }
  const Slot child = where == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
  wire::ExtremeReply got;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  const grpc::Status st = slot.Peer(child)->Extreme(&ctx, *q, &got);
  if (!st.ok())
    return absl::Status(ToAbsl(st).code(),
                        absl::StrCat(hold.where, "slot ", child, ": ", st.error_message()));
  if (!got.found() || got.id() != id)
    return absl::InternalError(absl::StrCat(hold.where, "slot ", child, " gave element ", got.id(),
                                            " where it offered ", id));
  for (const wire::SlotSummary& sum : got.slots()) {
    *reply->add_slots() = sum;
    if (sum.slot() != child) continue;
    auto box = FromWire(sum.subtree_box(), "subtree_box");
    if (!box.ok()) return box.status();
    state.SetChildSummary(where, *box, sum.subtree_elements());
  }
  *reply->mutable_element() = got.element();
  reply->set_transfers(got.transfers());
  rebuilt.AddFrom(got);
  return absl::OkStatus();
}

}  // namespace

absl::Status SlotEditor::Edit(const wire::EditBatch& batch, wire::EditReply& reply) {
  EditScope scope(slot_, "edit", batch.edit_key());
  if (!scope.status().ok()) return scope.status();
  absl::Status st;
  absl::StatusOr<std::shared_ptr<const SlotGeometry>> prebuilt = nullptr;
  uint64_t prebuilt_at = 0;
  {
    EditRun run(slot_, scope, &batch, &reply);
    st = run.Run();
    if (run.builder.joinable()) run.builder.join();
    prebuilt = std::move(run.prebuilt);
    prebuilt_at = run.prebuilt_at;
  }
  return scope.Finish(st, reply, /*own=*/true, std::move(prebuilt), prebuilt_at);
}

absl::Status SlotEditor::Extreme(const wire::ExtremeRequest& request, wire::ExtremeReply& reply) {
  EditScope scope(slot_, "extreme", request.edit_key());
  if (!scope.status().ok()) return scope.status();
  ExtremeRun run(slot_, scope, &request, &reply);
  absl::Status st = run.Find();
  if (st.ok()) st = run.Take();
  return scope.Finish(st, reply, /*own=*/request.take());
}

}  // namespace treeray

#include "cli/tree_report.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "cluster/scene_wire.h"
#include "common/interval_rules.h"
#include "common/tree_slots.h"

namespace treeray {
namespace {

nlohmann::json IntervalJson(const Interval& i) {
  if (i.Empty()) return nullptr;
  return {i.lo, i.hi};
}

std::string IntervalText(const nlohmann::json& j) {
  if (j.is_null()) return "-";
  return absl::StrFormat("[%.6g, %.6g]", j[0].get<double>(), j[1].get<double>());
}

}  // namespace

nlohmann::json TreeReportJson(const SceneTree& st, const absl::Status& invariants,
                              uint64_t edit_transfers, int edits) {
  const IntervalTree& t = st.tree();
  const TreeBalance b = t.Balance();
  nlohmann::json j;
  j["nodes"] = t.slot_count();
  j["capacity"] = t.capacity();
  j["elements"] = b.elements;
  j["invariants_ok"] = invariants.ok();
  if (!invariants.ok()) j["invariant_error"] = std::string(invariants.message());
  j["max_per_slot"] = b.max_per_slot;
  j["mean_per_slot"] = b.mean_per_slot;
  j["max_over_mean"] = b.max_over_mean;
  j["empty_slots"] = b.empty_slots;
  j["over_capacity"] = b.over_capacity;
  j["depth_share"] = b.depth_share;
  j["edits"] = edits;
  j["edit_transfers"] = edit_transfers;
  nlohmann::json slots = nlohmann::json::array();
  for (Slot k = 1; k <= t.slot_count(); ++k) {
    const SlotState& s = t.slot(k);
    slots.push_back(
        {{"slot", k},
         {"code", PathCode(k)},
         {"axis", std::string(1, "xyz"[s.axis()])},
         {"elements", s.size()},
         {"C", IntervalJson(s.C())},
         {"L", IntervalJson(s.ChildCount(kLeftSide) ? s.ChildInterval(kLeftSide) : Interval{})},
         {"R", IntervalJson(s.ChildCount(kRightSide) ? s.ChildInterval(kRightSide) : Interval{})},
         {"fill", static_cast<double>(s.size()) / t.capacity()},
         {"private_share",
          s.SubtreeCount() > 0 ? nlohmann::json(t.PrivateShare(k)) : nlohmann::json()}});
  }
  j["slots"] = slots;
  return j;
}

std::string TreeReportText(const nlohmann::json& j) {
  std::string out = absl::StrFormat("%-6s %-10s %-4s %9s %-26s %-26s %-26s %6s %8s\n", "slot",
                                    "code", "axis", "elements", "C", "L", "R", "fill", "private");
  for (const auto& s : j["slots"]) {
    absl::StrAppendFormat(
        &out, "%-6d %-10s %-4s %9d %-26s %-26s %-26s %6.2f %8s\n", s["slot"].get<int>(),
        s["code"].get<std::string>(), s["axis"].get<std::string>(), s["elements"].get<uint64_t>(),
        IntervalText(s["C"]), IntervalText(s["L"]), IntervalText(s["R"]), s["fill"].get<double>(),
        s["private_share"].is_null() ? std::string("-")
                                     : absl::StrFormat("%.3f", s["private_share"].get<double>()));
  }
  absl::StrAppendFormat(&out, "invariants: %s\n",
                        j["invariants_ok"].get<bool>()
                            ? "ok"
                            : "VIOLATED: " + j["invariant_error"].get<std::string>());
  absl::StrAppendFormat(
      &out,
      "balance: %d elements on %d slots, capacity %d; max/mean %.3f (max %d, mean %.1f); "
      "%d empty slots; %d elements above capacity\n",
      j["elements"].get<uint64_t>(), j["nodes"].get<int>(), j["capacity"].get<uint64_t>(),
      j["max_over_mean"].get<double>(), j["max_per_slot"].get<uint64_t>(),
      j["mean_per_slot"].get<double>(), j["empty_slots"].get<uint64_t>(),
      j["over_capacity"].get<uint64_t>());
  out += "share of elements by depth:";
  int d = 0;
  for (const auto& v : j["depth_share"])
    absl::StrAppendFormat(&out, " %d:%.3f", d++, v.get<double>());
  out += "\n";
  if (j["edits"].get<int>() > 0)
    absl::StrAppendFormat(&out, "edits: %d applied first; %d element transfers between slots\n",
                          j["edits"].get<int>(), j["edit_transfers"].get<uint64_t>());
  return out;
}

}  // namespace treeray

namespace treeray {

absl::Status CheckTreeInvariants(const std::vector<wire::NodeStatus>& slots, uint64_t elements,
                                 uint64_t copies_revision) {
  const Slot n = static_cast<Slot>(slots.size());
  std::vector<Box> hull(n + 2);
  std::vector<uint64_t> count(n + 2, 0);
  uint64_t sum = 0, squares = 0, held = 0;
  for (Slot k = n; k >= 1; --k) {
    const wire::NodeStatus& s = slots[k - 1];
    const std::string at = absl::StrCat("slot ", k, " (", PathCode(k), ")");
    if (s.slot() != k)
      return absl::InternalError(absl::StrCat(at, ": answered as slot ", s.slot()));
    if (!s.store_matches())
      return absl::InternalError(
          absl::StrCat(at, ": its intersector's elements are not its state's"));
    if (!s.violation().empty()) return absl::InternalError(absl::StrCat(at, ": ", s.violation()));
    auto c = FromWire(s.c_box(), "c_box");
    if (!c.ok()) return c.status();
    Box t = *c;
    uint64_t m = s.elements();
    for (int side = 0; side < 2; ++side) {
      const Slot ch = side == 0 ? LeftSlot(k) : RightSlot(k);
      if (ch > n) continue;
      if (s.child_boxes_size() != 2 || s.child_counts_size() != 2)
        return absl::InternalError(absl::StrCat(at, ": no child summaries"));
      auto stored = FromWire(s.child_boxes(side), "child_boxes");
      if (!stored.ok()) return stored.status();
      const bool both_empty = stored->Empty() && hull[ch].Empty();
      if (!both_empty && (stored->lo != hull[ch].lo || stored->hi != hull[ch].hi))
        return absl::InternalError(absl::StrCat(at, ": stored box of child ", ch, " ",
                                                stored->ToString(), " != its true hull ",
                                                hull[ch].ToString()));
      if (s.child_counts(side) != count[ch])
        return absl::InternalError(absl::StrCat(at, ": stored count of child ", ch, " ",
                                                s.child_counts(side), " != ", count[ch]));
      t.Extend(hull[ch]);
      m += count[ch];
    }
    // The rules again on the true hulls (equal to the stored ones by now).
    const int a = DividingAxis(k);
    const Interval l = LeftSlot(k) <= n ? AxisInterval(hull[LeftSlot(k)], a) : Interval{};
    const Interval r = RightSlot(k) <= n ? AxisInterval(hull[RightSlot(k)], a) : Interval{};
    if (std::string v = RuleViolation(s.elements() > 0 ? AxisInterval(*c, a) : Interval{}, l, r);
        !v.empty())
      return absl::InternalError(absl::StrCat(at, ": ", v));
    hull[k] = t;
    count[k] = m;
    held += s.elements();
    sum += s.id_sum();
    squares += s.id_square_sum();
  }
  // Copies of the revision frames test must equal their sources.
  for (Slot k = 1; k <= n && copies_revision != 0; ++k) {
    const wire::NodeStatus& s = slots[k - 1];
    if (s.copies_revision() != copies_revision) continue;  // tests none
    for (const wire::HeldCopy& c : s.copies()) {
      const std::string at =
          absl::StrCat("slot ", k, " (", PathCode(k), "): copy of slot ", c.of_slot());
      // Ancestors' sets, or (a whole scene's copies) any slot's.
      if (c.of_slot() < 1 || c.of_slot() > n)
        return absl::InternalError(at + ", which is not in the tree");
      const wire::NodeStatus& src = slots[c.of_slot() - 1];
      if (c.elements() != src.elements() || c.fingerprint() != src.own_fingerprint())
        return absl::InternalError(absl::StrCat(at, ": ", c.elements(),
                                                " elements that differ from its ", src.elements()));
    }
  }
  uint64_t want_sum = 0, want_squares = 0;
  for (uint64_t id = 1; id <= elements; ++id) {
    want_sum += id;
    want_squares += id * id;
  }
  if (held != elements || sum != want_sum || squares != want_squares)
    return absl::InternalError(absl::StrCat("the slots hold ", held, " elements of ", elements,
                                            held == elements ? ", but not each id once" : ""));
  return absl::OkStatus();
}

}  // namespace treeray

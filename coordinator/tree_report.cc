#include "coordinator/tree_report.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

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

nlohmann::json TreeReportJson(const SceneTree& st, const absl::Status& invariants, uint64_t edit_transfers,
                              int edits) {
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
    slots.push_back({{"slot", k},
                     {"code", PathCode(k)},
                     {"axis", std::string(1, "xyz"[s.axis()])},
                     {"elements", s.size()},
                     {"C", IntervalJson(s.C())},
                     {"L", IntervalJson(s.ChildCount(kLeftSide) ? s.ChildInterval(kLeftSide) : Interval{})},
                     {"R", IntervalJson(s.ChildCount(kRightSide) ? s.ChildInterval(kRightSide) : Interval{})},
                     {"fill", static_cast<double>(s.size()) / t.capacity()},
                     {"private_share", s.SubtreeCount() > 0 ? nlohmann::json(t.PrivateShare(k)) : nlohmann::json()}});
  }
  j["slots"] = slots;
  return j;
}

std::string TreeReportText(const nlohmann::json& j) {
  std::string out = absl::StrFormat("%-6s %-10s %-4s %9s %-26s %-26s %-26s %6s %8s\n", "slot", "code", "axis",
                                    "elements", "C", "L", "R", "fill", "private");
  for (const auto& s : j["slots"]) {
    absl::StrAppendFormat(&out, "%-6d %-10s %-4s %9d %-26s %-26s %-26s %6.2f %8s\n", s["slot"].get<int>(),
                          s["code"].get<std::string>(), s["axis"].get<std::string>(), s["elements"].get<uint64_t>(),
                          IntervalText(s["C"]), IntervalText(s["L"]), IntervalText(s["R"]), s["fill"].get<double>(),
                          s["private_share"].is_null() ? std::string("-")
                                                       : absl::StrFormat("%.3f", s["private_share"].get<double>()));
  }
  absl::StrAppendFormat(&out, "invariants: %s\n",
                        j["invariants_ok"].get<bool>() ? "ok" : "VIOLATED: " + j["invariant_error"].get<std::string>());
  absl::StrAppendFormat(&out,
                        "balance: %d elements on %d slots, capacity %d; max/mean %.3f (max %d, mean %.1f); "
                        "%d empty slots; %d elements above capacity\n",
                        j["elements"].get<uint64_t>(), j["nodes"].get<int>(), j["capacity"].get<uint64_t>(),
                        j["max_over_mean"].get<double>(), j["max_per_slot"].get<uint64_t>(),
                        j["mean_per_slot"].get<double>(), j["empty_slots"].get<uint64_t>(),
                        j["over_capacity"].get<uint64_t>());
  out += "share of elements by depth:";
  int d = 0;
  for (const auto& v : j["depth_share"]) absl::StrAppendFormat(&out, " %d:%.3f", d++, v.get<double>());
  out += "\n";
  if (j["edits"].get<int>() > 0)
    absl::StrAppendFormat(&out, "edits: %d applied first; %d element transfers between slots\n", j["edits"].get<int>(),
                          j["edit_transfers"].get<uint64_t>());
  return out;
}

}  // namespace treeray

#include "common/interval_tree.h"

#include <algorithm>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace treeray {

// ---------------------------------------------------------------- SlotState

SlotState::SlotState(Slot slot, Slot slot_count)
    : slot_(slot), axis_(slot ? DividingAxis(slot) : 0) {
  for (int side = 0; side < 2; ++side) {
    const Slot c = side == kLeftSide ? LeftSlot(slot) : RightSlot(slot);
    child_slots_[side] = slot > 0 && c <= slot_count ? SubtreeSlotCount(c, slot_count) : 0;
  }
}

void SlotState::Accept(const TreeElement& e) {
  boxes_[e.id] = e.box;
  by_lo_.insert({e.box.lo[axis_], e.id});
  by_hi_.insert({e.box.hi[axis_], e.id});
  if (!c_box_stale_) c_box_.Extend(e.box);
}

void SlotState::AcceptBatch(const std::vector<TreeElement>& batch) {
  boxes_.reserve(boxes_.size() + batch.size());
  std::vector<std::pair<double, ElementId>> lo, hi;
  lo.reserve(batch.size());
  hi.reserve(batch.size());
  for (const TreeElement& e : batch) {
    boxes_[e.id] = e.box;
    lo.push_back({e.box.lo[axis_], e.id});
    hi.push_back({e.box.hi[axis_], e.id});
    if (!c_box_stale_) c_box_.Extend(e.box);
  }
  std::sort(lo.begin(), lo.end());
  std::sort(hi.begin(), hi.end());
  by_lo_.insert(lo.begin(), lo.end());
  by_hi_.insert(hi.begin(), hi.end());
}

bool SlotState::Remove(ElementId id) {
  auto it = boxes_.find(id);
  if (it == boxes_.end()) return false;
  by_lo_.erase({it->second.lo[axis_], id});
  by_hi_.erase({it->second.hi[axis_], id});
  boxes_.erase(it);
  c_box_stale_ = true;  // a hull cannot shrink incrementally
  return true;
}

const Box* SlotState::BoxOf(ElementId id) const {
  auto it = boxes_.find(id);
  return it == boxes_.end() ? nullptr : &it->second;
}

void SlotState::AddRest(const Box& hull, uint64_t count) {
  if (count == 0) return;
  rest_box_.Extend(hull);
  rest_count_ += count;
  if (!c_box_stale_) c_box_.Extend(hull);
}

void SlotState::KeepSummaryOnly() { SetSummary(CBox(), size()); }

void SlotState::SetSummary(const Box& c_box, uint64_t count) {
  absl::flat_hash_map<ElementId, Box>().swap(boxes_);
  by_lo_.clear();
  by_hi_.clear();
  rest_box_ = count > 0 ? c_box : Box();
  rest_count_ = count;
  c_box_ = rest_box_;
  c_box_stale_ = false;
}

void SlotState::Refill(const std::vector<TreeElement>& elements) {
  SetSummary(Box(), 0);
  AcceptBatch(elements);
}

Interval SlotState::C() const {
  Interval c = rest_count_ > 0 ? AxisInterval(rest_box_, axis_) : Interval{};
  if (!boxes_.empty()) c.Extend({by_lo_.begin()->first, by_hi_.rbegin()->first});
  return c;
}

const Box& SlotState::CBox() const {
  if (c_box_stale_) {
    c_box_ = rest_box_;
    for (const auto& [id, b] : boxes_) c_box_.Extend(b);
    c_box_stale_ = false;
  }
  return c_box_;
}

Box SlotState::SubtreeBox() const {
  Box b = CBox();
  b.Extend(child_box_[0]);
  b.Extend(child_box_[1]);
  return b;
}

void SlotState::SetChildSummary(int side, const Box& box, uint64_t count) {
  child_box_[side] = box;
  child_count_[side] = count;
}

double SlotState::ChildFill(int side, uint64_t capacity) const {
  if (child_slots_[side] == 0) return kInfinity;
  return static_cast<double>(child_count_[side]) /
         (static_cast<double>(capacity) * child_slots_[side]);
}

Interval SlotState::CWithout(ElementId id, const Interval& e) const {
  if (size() <= 1) return {};
  const Interval rest = rest_count_ > 0 ? AxisInterval(rest_box_, axis_) : Interval{};
  Interval c = C();
  if (by_lo_.begin()->second == id || by_lo_.begin()->first == e.lo) {
    auto it = by_lo_.begin();
    if (it->second == id) ++it;
    c.lo = std::min(it != by_lo_.end() ? it->first : kInfinity, rest.lo);
  }
  if (by_hi_.rbegin()->second == id || by_hi_.rbegin()->first == e.hi) {
    auto it = by_hi_.rbegin();
    if (it->second == id) ++it;
    c.hi = std::max(it != by_hi_.rend() ? it->first : -kInfinity, rest.hi);
  }
  return c;
}

bool SlotState::MoveKeepsRules(ElementId id, int side) const {
  const Box* b = BoxOf(id);
  if (b == nullptr || !HasChild(side)) return false;
  const Interval e = AxisInterval(*b, axis_);
  Interval l = ChildInterval(kLeftSide), r = ChildInterval(kRightSide);
  (side == kLeftSide ? l : r).Extend(e);
  return RulesHold(CWithout(id, e), l, r);
}

std::optional<SlotState::Move> SlotState::ChooseMove(uint64_t capacity) const {
  if (size() <= capacity || boxes_.empty()) return std::nullopt;
  if (!HasChild(kLeftSide) && !HasChild(kRightSide)) return std::nullopt;
  const int first =
      ChildFill(kLeftSide, capacity) <= ChildFill(kRightSide, capacity) ? kLeftSide : kRightSide;
  for (int side : {first, 1 - first}) {
    if (!HasChild(side)) continue;
    const ElementId candidate =
        side == kLeftSide ? by_hi_.begin()->second : by_lo_.rbegin()->second;
    if (MoveKeepsRules(candidate, side)) return Move{candidate, side};
  }
  return std::nullopt;
}

std::optional<SlotState::Settled> SlotState::SettleOne(uint64_t capacity) {
  const std::optional<Move> m = ChooseMove(capacity);
  if (!m) return std::nullopt;
  const TreeElement e{m->id, *BoxOf(m->id)};
  Remove(m->id);
  Box grown = child_box_[m->side];
  grown.Extend(e.box);
  SetChildSummary(m->side, grown, child_count_[m->side] + 1);
  return Settled{m->side, e};
}

std::optional<int> SlotState::RepairSide() const {
  const Interval c = C(), l = ChildInterval(kLeftSide), r = ChildInterval(kRightSide);
  const bool has_l = ChildCount(kLeftSide) > 0, has_r = ChildCount(kRightSide) > 0;
  if (c.Empty()) {
    if (!has_l && !has_r) return std::nullopt;
    return has_l ? kLeftSide : kRightSide;
  }
  if (has_r && !(c.lo < r.lo)) return kRightSide;
  if (has_l && !(c.hi > l.hi)) return kLeftSide;
  return std::nullopt;
}

SlotState::Where SlotState::MayHold(const Box& b) const {
  const Interval e = AxisInterval(b, axis_);
  Where w;
  w.centre = size() > 0 && C().Contains(e);
  w.left = child_count_[0] > 0 && ChildInterval(kLeftSide).Contains(e);
  w.right = child_count_[1] > 0 && ChildInterval(kRightSide).Contains(e);
  return w;
}

std::optional<TreeElement> SlotState::Extreme(int axis, bool least_lo) const {
  std::optional<TreeElement> best;
  for (const auto& [id, b] : boxes_) {
    const double v = least_lo ? b.lo[axis] : b.hi[axis];
    if (!best) {
      best = TreeElement{id, b};
      continue;
    }
    const double bv = least_lo ? best->box.lo[axis] : best->box.hi[axis];
    if ((least_lo ? v < bv : v > bv) || (v == bv && id < best->id)) best = TreeElement{id, b};
  }
  return best;
}

std::string SlotState::ToString() const {
  return absl::StrFormat("Slot{%d %s axis=%c n=%d C=%s L=%s R=%s}", slot_, PathCode(slot_),
                         "xyz"[axis_], size(), C().ToString(), ChildInterval(0).ToString(),
                         ChildInterval(1).ToString());
}

// ------------------------------------------------------------- IntervalTree

IntervalTree::IntervalTree(Slot slot_count, uint64_t capacity)
    : n_(std::max<Slot>(1, slot_count)), capacity_(std::max<uint64_t>(1, capacity)) {
  slots_.reserve(n_ + 1);
  slots_.emplace_back(0, 0);
  for (Slot k = 1; k <= n_; ++k) slots_.emplace_back(k, n_);
}

uint64_t IntervalTree::DefaultCapacity(uint64_t elements, Slot slots) {
  return std::max<uint64_t>(1, (elements + slots - 1) / std::max<Slot>(1, slots));
}

void IntervalTree::Report(Slot k) {
  if (k == kRootSlot) return;
  const SlotState& s = slots_[k];
  slots_[ParentSlot(k)].SetChildSummary(IsLeftChild(k) ? kLeftSide : kRightSide, s.SubtreeBox(),
                                        s.SubtreeCount());
}

void IntervalTree::ReportUp(Slot k) {
  for (; k > kRootSlot; k = ParentSlot(k)) Report(k);
}

void IntervalTree::BalanceFrom(Slot k) {
  SlotState& s = slots_[k];
  bool sent[2] = {false, false};
  while (auto m = s.ChooseMove(capacity_)) {
    const Slot child = m->side == kLeftSide ? LeftSlot(k) : RightSlot(k);
    const TreeElement e{m->id, *s.BoxOf(m->id)};
    s.Remove(m->id);
    slots_[child].Accept(e);
    // The child's summary grows by exactly this element.
    Box b = s.ChildBox(m->side);
    b.Extend(e.box);
    s.SetChildSummary(m->side, b, s.ChildCount(m->side) + 1);
    sent[m->side] = true;
    ++transfers_;
  }
  // Children balance in turn; their subtree summaries do not change.
  if (sent[kLeftSide]) BalanceFrom(LeftSlot(k));
  if (sent[kRightSide]) BalanceFrom(RightSlot(k));
}

void IntervalTree::InsertAll(std::vector<TreeElement> elements) {
  if (slots_[kRootSlot].SubtreeCount() == 0) {
    // An empty tree places as a cluster does: boundaries from a sample,
    // then every element straight to its slot.
    BoxSample sample;
    for (const TreeElement& e : elements) sample.Add(e.id, e.box);
    PlaceBatch(kRootSlot, std::move(elements), PlacementPlan::FromSample(sample, n_, capacity_));
    return;
  }
  for (const TreeElement& e : elements) slots_[kRootSlot].Accept(e);
  BalanceFrom(kRootSlot);
}

void IntervalTree::PlaceBatch(Slot k, std::vector<TreeElement> batch, const PlacementPlan& plan) {
  SlotState& s = slots_[k];
  std::vector<TreeElement> keep, to[2];
  for (const TreeElement& e : batch) {
    const int side =
        s.HasChild(kLeftSide) ? SplitSide(plan.split(k), AxisInterval(e.box, s.axis())) : -1;
    (side < 0 ? keep : to[side]).push_back(e);
  }
  std::vector<TreeElement>().swap(batch);
  s.AcceptBatch(keep);
  Box sent_box[2];
  for (int side = 0; side < 2; ++side) {
    for (const TreeElement& e : to[side]) sent_box[side].Extend(e.box);
    if (!to[side].empty()) s.SetChildSummary(side, sent_box[side], to[side].size());
  }
  // The paper's balancing settles what the split left above capacity, as
  // a node does at the end of its stream (node/placement.h).
  while (const std::optional<SlotState::Settled> m = s.SettleOne(capacity_))
    to[m->side].push_back(m->element);
  for (int side = 0; side < 2; ++side) {
    if (to[side].empty()) continue;
    const Slot child = side == kLeftSide ? LeftSlot(k) : RightSlot(k);
    transfers_ += to[side].size();
    PlaceBatch(child, std::move(to[side]), plan);
    Report(child);
  }
}

absl::Status IntervalTree::Insert(const TreeElement& e) {
  if (Locate(e.id, e.box))
    return absl::AlreadyExistsError(absl::StrCat("element ", e.id, " is already stored"));
  // Adding to a node's C never breaks that node's rules.
  slots_[kRootSlot].Accept(e);
  BalanceFrom(kRootSlot);
  return absl::OkStatus();
}

std::optional<Slot> IntervalTree::Locate(ElementId id, const Box& box, int* visited) const {
  std::vector<Slot> open = {kRootSlot};
  while (!open.empty()) {
    const Slot k = open.back();
    open.pop_back();
    if (visited) ++*visited;
    const SlotState& s = slots_[k];
    const SlotState::Where w = s.MayHold(box);
    if (w.centre && s.BoxOf(id) != nullptr) return k;
    if (w.right) open.push_back(RightSlot(k));
    if (w.left) open.push_back(LeftSlot(k));
  }
  return std::nullopt;
}

std::optional<TreeElement> IntervalTree::TakeExtreme(Slot root, int axis, bool least_lo) {
  // Find the node holding the extreme, pruning subtrees by their boxes.
  std::optional<TreeElement> best;
  Slot best_slot = 0;
  std::vector<Slot> open = {root};
  auto better = [&](double v) {
    if (!best) return true;
    const double bv = least_lo ? best->box.lo[axis] : best->box.hi[axis];
    return least_lo ? v <= bv : v >= bv;
  };
  while (!open.empty()) {
    const Slot k = open.back();
    open.pop_back();
    const SlotState& s = slots_[k];
    if (auto e = s.Extreme(axis, least_lo)) {
      const double v = least_lo ? e->box.lo[axis] : e->box.hi[axis];
      const double bv = best ? (least_lo ? best->box.lo[axis] : best->box.hi[axis]) : 0;
      if (!best || (least_lo ? v < bv : v > bv) || (v == bv && e->id < best->id)) {
        best = e;
        best_slot = k;
      }
    }
    for (int side = 0; side < 2; ++side) {
      if (s.ChildCount(side) == 0) continue;
      const Box& cb = s.ChildBox(side);
      if (better(least_lo ? cb.lo[axis] : cb.hi[axis]))
        open.push_back(side == 0 ? LeftSlot(k) : RightSlot(k));
    }
  }
  if (!best) return std::nullopt;
  slots_[best_slot].Remove(best->id);
  ++transfers_;
  Repair(best_slot);
  for (Slot k = best_slot; k != root; k = ParentSlot(k)) Report(k);
  return best;
}

void IntervalTree::Repair(Slot k) {
  // Only a shrinking C can break a node's rules: C.lo may rise to R.lo or
  // beyond, C.hi may fall to L.hi or below. And an empty C above a
  // non-empty subtree would let the next element that enters C break them
  // (adding to a non-empty C never can), so C is refilled too. Each time the
  // element that defines R.lo (or L.hi) is pulled up into C; that leaves
  // k's subtree unchanged, so nothing above k is affected.
  SlotState& s = slots_[k];
  while (const std::optional<int> pull = s.RepairSide()) {
    const int side = *pull;
    const Slot child = side == kLeftSide ? LeftSlot(k) : RightSlot(k);
    auto e = TakeExtreme(child, s.axis(), /*least_lo=*/side == kRightSide);
    Report(child);
    if (!e) return;
    s.Accept(*e);
  }
}

absl::Status IntervalTree::Remove(ElementId id, const Box& box) {
  auto k = Locate(id, box);
  if (!k) return absl::NotFoundError(absl::StrCat("element ", id, " is not in the tree"));
  slots_[*k].Remove(id);
  Repair(*k);
  ReportUp(*k);
  return absl::OkStatus();
}

absl::Status IntervalTree::Move(ElementId id, const Box& old_box, const Box& new_box) {
  auto where = Locate(id, old_box);
  if (!where) return absl::NotFoundError(absl::StrCat("element ", id, " is not in the tree"));
  const Slot k = *where;
  // Would every rule hold with the element at k under its new box? Check k
  // and each ancestor with its new child-subtree hull.
  SlotState& s = slots_[k];
  Box c_box;
  Interval c;
  for (const auto& [eid, b] : s.elements()) {
    const Box& bb = eid == id ? new_box : b;
    c_box.Extend(bb);
  }
  c = AxisInterval(c_box, s.axis());
  bool stays = RulesHold(c, s.ChildInterval(kLeftSide), s.ChildInterval(kRightSide));
  Box sub = c_box;
  sub.Extend(s.ChildBox(kLeftSide));
  sub.Extend(s.ChildBox(kRightSide));
  for (Slot j = k; stays && j > kRootSlot; j = ParentSlot(j)) {
    const SlotState& p = slots_[ParentSlot(j)];
    const int side = IsLeftChild(j) ? kLeftSide : kRightSide;
    Interval l = p.ChildInterval(kLeftSide), r = p.ChildInterval(kRightSide);
    (side == kLeftSide ? l : r) = AxisInterval(sub, p.axis());
    stays = RulesHold(p.C(), l, r);
    Box up = p.CBox();
    up.Extend(sub);
    up.Extend(p.ChildBox(1 - side));
    sub = up;
  }
  if (stays) {
    s.Remove(id);
    s.Accept({id, new_box});
    ReportUp(k);
    return absl::OkStatus();
  }
  s.Remove(id);
  Repair(k);
  ReportUp(k);
  ++transfers_;
  slots_[kRootSlot].Accept({id, new_box});
  BalanceFrom(kRootSlot);
  return absl::OkStatus();
}

absl::Status IntervalTree::CheckInvariants() const {
  std::vector<Box> sub(n_ + 2);
  std::vector<uint64_t> count(n_ + 2, 0);
  absl::flat_hash_set<ElementId> seen;
  for (Slot k = n_; k >= 1; --k) {
    const SlotState& s = slots_[k];
    Box c;
    for (const auto& [id, b] : s.elements()) {
      c.Extend(b);
      if (!seen.insert(id).second)
        return absl::InternalError(
            absl::StrCat("element ", id, " stored twice (again at slot ", k, ")"));
    }
    Box t = c;
    uint64_t n = s.size();
    for (int side = 0; side < 2; ++side) {
      const Slot ch = side == 0 ? LeftSlot(k) : RightSlot(k);
      if (ch > n_) continue;
      t.Extend(sub[ch]);
      n += count[ch];
      const Box& stored = s.ChildBox(side);
      const bool both_empty = stored.Empty() && sub[ch].Empty();
      if (!both_empty && (stored.lo != sub[ch].lo || stored.hi != sub[ch].hi))
        return absl::InternalError(
            absl::StrCat("slot ", k, " (", PathCode(k), "): stored box of child ", ch, " ",
                         stored.ToString(), " != true hull ", sub[ch].ToString()));
      if (s.ChildCount(side) != count[ch])
        return absl::InternalError(absl::StrCat("slot ", k, ": stored count of child ", ch, " ",
                                                s.ChildCount(side), " != ", count[ch]));
    }
    const int a = s.axis();
    const Interval l = LeftSlot(k) <= n_ ? AxisInterval(sub[LeftSlot(k)], a) : Interval{};
    const Interval r = RightSlot(k) <= n_ ? AxisInterval(sub[RightSlot(k)], a) : Interval{};
    if (std::string v = RuleViolation(AxisInterval(c, a), l, r); !v.empty())
      return absl::InternalError(absl::StrCat("slot ", k, " (", PathCode(k), "): ", v));
    sub[k] = t;
    count[k] = n;
  }
  return absl::OkStatus();
}

namespace {
double Volume(const Box& b) {
  if (b.Empty()) return 0;
  const Vec3 d = b.hi - b.lo;
  return d.x * d.y * d.z;
}
Box Intersect(const Box& a, const Box& b) {
  Box r{glm::max(a.lo, b.lo), glm::min(a.hi, b.hi)};
  return r;
}
}  // namespace

double IntervalTree::PrivateShare(Slot k) const {
  const Box s = slots_[k].SubtreeBox();
  const double total = Volume(s);
  if (k == kRootSlot || total <= 0) return 1.0;
  std::vector<Box> cover;
  for (Slot a = ParentSlot(k); a >= kRootSlot; a = ParentSlot(a)) {
    const Box c = Intersect(slots_[a].CBox(), s);
    if (!c.Empty() && Volume(c) > 0) cover.push_back(c);
    if (a == kRootSlot) break;
  }
  if (cover.empty()) return 1.0;
  // Exact union volume by coordinate compression (at most depth boxes).
  std::vector<double> xs[3];
  for (int ax = 0; ax < 3; ++ax) {
    xs[ax] = {s.lo[ax], s.hi[ax]};
    for (const Box& c : cover) {
      xs[ax].push_back(c.lo[ax]);
      xs[ax].push_back(c.hi[ax]);
    }
    std::sort(xs[ax].begin(), xs[ax].end());
    xs[ax].erase(std::unique(xs[ax].begin(), xs[ax].end()), xs[ax].end());
  }
  double covered = 0;
  for (size_t i = 0; i + 1 < xs[0].size(); ++i)
    for (size_t j = 0; j + 1 < xs[1].size(); ++j)
      for (size_t m = 0; m + 1 < xs[2].size(); ++m) {
        const Vec3 mid(0.5 * (xs[0][i] + xs[0][i + 1]), 0.5 * (xs[1][j] + xs[1][j + 1]),
                       0.5 * (xs[2][m] + xs[2][m + 1]));
        for (const Box& c : cover)
          if (c.Contains(mid)) {
            covered +=
                (xs[0][i + 1] - xs[0][i]) * (xs[1][j + 1] - xs[1][j]) * (xs[2][m + 1] - xs[2][m]);
            break;
          }
      }
  return std::clamp(1.0 - covered / total, 0.0, 1.0);
}

bool IntervalTree::SegmentNeedsAncestors(Slot k, const Vec3& p0, const Vec3& p1) const {
  const Vec3 d = p1 - p0;
  for (Slot a = ParentSlot(k); a >= kRootSlot; a = ParentSlot(a)) {
    if (slots_[a].size() > 0 && IntersectSlabs(slots_[a].CBox(), p0, d, 0, 1).hit) return true;
    if (a == kRootSlot) break;
  }
  return false;
}

TreeBalance IntervalTree::Balance() const {
  TreeBalance b;
  b.per_slot.resize(n_);
  b.depth_share.assign(SlotDepth(n_) + 1, 0);
  for (Slot k = 1; k <= n_; ++k) {
    const uint64_t n = slots_[k].size();
    b.per_slot[k - 1] = n;
    b.elements += n;
    b.max_per_slot = std::max(b.max_per_slot, n);
    b.empty_slots += n == 0;
    b.over_capacity += n > capacity_ ? n - capacity_ : 0;
    b.depth_share[SlotDepth(k)] += n;
  }
  b.mean_per_slot = static_cast<double>(b.elements) / n_;
  b.max_over_mean = b.mean_per_slot > 0 ? b.max_per_slot / b.mean_per_slot : 0;
  for (double& d : b.depth_share) d = b.elements ? d / b.elements : 0;
  return b;
}

}  // namespace treeray

#include "common/placement_plan.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace treeray {
namespace {

// splitmix64's finaliser: ids that follow each other hash far apart.
uint64_t HashId(ElementId id) {
  uint64_t z = static_cast<uint64_t>(id) + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// One side of a slot's boxes on its axis (their his, or their los),
// sorted, each with its mass: as if every box were repeated mass times,
// so that unit masses give the plain counts.
class MassSorted {
 public:
  void Build(std::vector<std::pair<double, uint32_t>> entries) {
    std::sort(entries.begin(), entries.end());
    values_.resize(entries.size());
    prefix_.assign(entries.size() + 1, 0);
    for (size_t i = 0; i < entries.size(); ++i) {
      values_[i] = entries[i].first;
      prefix_[i + 1] = prefix_[i] + entries[i].second;
    }
  }
  uint64_t total() const { return prefix_.back(); }
  const std::vector<double>& values() const { return values_; }
  // The mass of the values < x, and > x.
  uint64_t Below(double x) const {
    return prefix_[std::lower_bound(values_.begin(), values_.end(), x) - values_.begin()];
  }
  uint64_t Above(double x) const {
    return total() - prefix_[std::upper_bound(values_.begin(), values_.end(), x) - values_.begin()];
  }
  // The value at position t (< total()) of the repeated sequence.
  double At(uint64_t t) const {
    const size_t j =
        std::upper_bound(prefix_.begin() + 1, prefix_.end(), t) - (prefix_.begin() + 1);
    return values_[j];
  }

 private:
  std::vector<double> values_;
  std::vector<uint64_t> prefix_;  // prefix_[j]: the mass of values_[0, j)
};

// One boundary p (left_below = right_above = p) that fills the two
// subtrees evenly: his < p go left, los > p go right, the straddlers stay.
// The answer lies in [from, to].
double EvenBoundary(const MassSorted& his, const MassSorted& los, double from, double to,
                    double left_slots, double right_slots) {
  std::vector<double> cand;
  for (const std::vector<double>* v : {&his.values(), &los.values()}) {
    auto lo = std::lower_bound(v->begin(), v->end(), from);
    auto hi = std::upper_bound(v->begin(), v->end(), to);
    cand.insert(cand.end(), lo, hi);
  }
  std::sort(cand.begin(), cand.end());
  cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
  auto left_fill = [&](double p) { return static_cast<double>(his.Below(p)) / left_slots; };
  auto right_fill = [&](double p) { return static_cast<double>(los.Above(p)) / right_slots; };
  auto fill = [&](double p) { return std::max(left_fill(p), right_fill(p)); };
  if (cand.empty()) return from;
  // The left fill grows with p and the right one shrinks: the first
  // candidate where left reaches right, or the one before it.
  size_t lo = 0, hi = cand.size();
  while (lo < hi) {
    const size_t mid = (lo + hi) / 2;
    if (left_fill(cand[mid]) >= right_fill(cand[mid]))
      hi = mid;
    else
      lo = mid + 1;
  }
  size_t best = std::min(lo, cand.size() - 1);
  if (best > 0 && fill(cand[best - 1]) <= fill(cand[best])) --best;
  return cand[best];
}

}  // namespace

absl::Status CheckSplit(const SlotSplit& s) {
  if (std::isnan(s.left_below) || std::isnan(s.right_above) || s.left_below > s.right_above)
    return absl::InvalidArgumentError(absl::StrCat(
        "split: left boundary ", s.left_below, " must not exceed right boundary ", s.right_above));
  return absl::OkStatus();
}

void BoxSample::Add(ElementId id, const Box& box) {
  ++offered_;
  const uint64_t h = HashId(id);
  auto by_hash = [](const Entry& a, const Entry& b) { return a.hash < b.hash; };
  if (entries_.size() < max_size_) {
    entries_.push_back({h, box});
    if (entries_.size() == max_size_) std::make_heap(entries_.begin(), entries_.end(), by_hash);
    return;
  }
  if (max_size_ == 0 || h >= entries_.front().hash) return;
  std::pop_heap(entries_.begin(), entries_.end(), by_hash);
  entries_.back() = {h, box};
  std::push_heap(entries_.begin(), entries_.end(), by_hash);
}

std::vector<Box> BoxSample::Boxes() const {
  std::vector<Box> out;
  out.reserve(entries_.size());
  for (const Entry& e : entries_) out.push_back(e.box);
  return out;
}

PlacementPlan PlacementPlan::FromSample(const BoxSample& sample, Slot slot_count, uint64_t capacity,
                                        const std::vector<uint32_t>& masses) {
  PlacementPlan plan;
  plan.splits_.resize(slot_count + 1);
  plan.shares_.assign(slot_count + 1, 0);
  const std::vector<Box> boxes = sample.Boxes();
  const bool unit = masses.size() != boxes.size();
  auto mass = [&](uint32_t i) -> uint64_t { return unit ? 1 : masses[i]; };
  uint64_t total_mass = 0;
  for (uint32_t i = 0; i < boxes.size(); ++i) total_mass += mass(i);
  // Elements each sampled box stands for.
  const double scale =
      boxes.empty() ? 1.0
                    : static_cast<double>(sample.offered()) / static_cast<double>(boxes.size());
  // A slot keeps `capacity` elements' worth of mass: with unit masses,
  // `capacity` sampled elements' share.
  const double keep_mass = boxes.empty() ? 0.0
                                         : static_cast<double>(capacity) / scale *
                                               static_cast<double>(total_mass) /
                                               static_cast<double>(boxes.size());
  auto scaled = [scale](size_t n) {
    return static_cast<uint64_t>(std::llround(static_cast<double>(n) * scale));
  };

  struct Todo {
    Slot slot;
    std::vector<uint32_t> members;  // indexes into `boxes`
  };
  std::vector<Todo> todo;
  todo.push_back({kRootSlot, std::vector<uint32_t>(boxes.size())});
  for (uint32_t i = 0; i < boxes.size(); ++i) todo.back().members[i] = i;
  std::vector<std::pair<double, uint32_t>> entries;
  MassSorted his, los;
  while (!todo.empty()) {
    Todo t = std::move(todo.back());
    todo.pop_back();
    const Slot k = t.slot;
    const size_t m = t.members.size();
    const bool has_left = LeftSlot(k) <= slot_count, has_right = RightSlot(k) <= slot_count;
    if (!has_left || m == 0) {
      plan.shares_[k] = scaled(m);
      continue;  // keeps what it is given (and the split keeps all)
    }
    const double left_slots = static_cast<double>(SubtreeSlotCount(LeftSlot(k), slot_count));
    const double right_slots =
        has_right ? static_cast<double>(SubtreeSlotCount(RightSlot(k), slot_count)) : 0.0;
    const int axis = DividingAxis(k);
    entries.resize(m);
    for (size_t i = 0; i < m; ++i) entries[i] = {boxes[t.members[i]].hi[axis], mass(t.members[i])};
    his.Build(entries);
    for (size_t i = 0; i < m; ++i) entries[i].first = boxes[t.members[i]].lo[axis];
    los.Build(entries);
    const uint64_t mt = his.total();
    const double rest = std::max(0.0, static_cast<double>(mt) - keep_mass);
    const uint64_t out = std::min<uint64_t>(mt, static_cast<uint64_t>(std::llround(rest)));
    const uint64_t to_left = std::min<uint64_t>(
        out, static_cast<uint64_t>(std::llround(rest * left_slots / (left_slots + right_slots))));
    const uint64_t to_right = out - to_left;
    // At most `to_left` of the mass has his below his.At(to_left); at most
    // `to_right` has los above los.At(mt - to_right - 1).
    SlotSplit s;
    s.left_below = to_left == 0 ? -kInfinity : to_left >= mt ? kInfinity : his.At(to_left);
    s.right_above = to_right == 0    ? kInfinity
                    : to_right >= mt ? -kInfinity
                                     : los.At(mt - to_right - 1);
    if (s.left_below > s.right_above) {
      // The two shares overlap: straddlers stay whatever is chosen.
      const double p = EvenBoundary(his, los, s.right_above, s.left_below, left_slots, right_slots);
      s.left_below = s.right_above = p;
    }
    plan.splits_[k] = s;
    Todo sides[2] = {{LeftSlot(k), {}}, {RightSlot(k), {}}};
    size_t kept = 0;
    for (uint32_t i : t.members) {
      const int side = SplitSide(s, AxisInterval(boxes[i], axis));
      if (side < 0)
        ++kept;
      else
        sides[side].members.push_back(i);
    }
    plan.shares_[k] = scaled(kept);
    std::vector<uint32_t>().swap(t.members);
    for (Todo& c : sides)
      if (c.slot <= slot_count) todo.push_back(std::move(c));
  }
  return plan;
}

Slot PlacementPlan::SlotOf(const Box& box) const {
  const Slot n = slot_count();
  Slot k = kRootSlot;
  for (;;) {
    const int side = SplitSide(splits_[k], AxisInterval(box, DividingAxis(k)));
    const Slot child = side == 0 ? LeftSlot(k) : RightSlot(k);
    if (side < 0 || child > n) return k;
    k = child;
  }
}

}  // namespace treeray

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

// How many of the sorted `v` are < x, and > x.
size_t CountBelow(const std::vector<double>& v, double x) {
  return static_cast<size_t>(std::lower_bound(v.begin(), v.end(), x) - v.begin());
}
size_t CountAbove(const std::vector<double>& v, double x) {
  return static_cast<size_t>(v.end() - std::upper_bound(v.begin(), v.end(), x));
}

// One boundary p (left_below = right_above = p) that fills the two
// subtrees evenly: his < p go left, los > p go right, the straddlers stay.
// `his` and `los` are sorted; the answer lies in [from, to].
double EvenBoundary(const std::vector<double>& his, const std::vector<double>& los, double from,
                    double to, double left_slots, double right_slots) {
  std::vector<double> cand;
  for (const std::vector<double>* v : {&his, &los}) {
    auto lo = std::lower_bound(v->begin(), v->end(), from);
    auto hi = std::upper_bound(v->begin(), v->end(), to);
    cand.insert(cand.end(), lo, hi);
  }
  std::sort(cand.begin(), cand.end());
  cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
  auto fill = [&](double p) {
    return std::max(CountBelow(his, p) / left_slots, CountAbove(los, p) / right_slots);
  };
  if (cand.empty()) return from;
  // The left fill grows with p and the right one shrinks: the first
  // candidate where left reaches right, or the one before it.
  size_t lo = 0, hi = cand.size();
  while (lo < hi) {
    const size_t mid = (lo + hi) / 2;
    if (CountBelow(his, cand[mid]) / left_slots >= CountAbove(los, cand[mid]) / right_slots)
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

PlacementPlan PlacementPlan::FromSample(const BoxSample& sample, Slot slot_count,
                                        uint64_t capacity) {
  PlacementPlan plan;
  plan.splits_.resize(slot_count + 1);
  plan.shares_.assign(slot_count + 1, 0);
  const std::vector<Box> boxes = sample.Boxes();
  // Elements each sampled box stands for.
  const double scale =
      boxes.empty() ? 1.0
                    : static_cast<double>(sample.offered()) / static_cast<double>(boxes.size());
  const double keep_sampled = static_cast<double>(capacity) / scale;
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
    const double rest = std::max(0.0, static_cast<double>(m) - keep_sampled);
    const size_t out = std::min<size_t>(m, static_cast<size_t>(std::llround(rest)));
    const size_t to_left = std::min<size_t>(
        out, static_cast<size_t>(std::llround(rest * left_slots / (left_slots + right_slots))));
    const size_t to_right = out - to_left;
    const int axis = DividingAxis(k);
    std::vector<double> his(m), los(m);
    for (size_t i = 0; i < m; ++i) {
      his[i] = boxes[t.members[i]].hi[axis];
      los[i] = boxes[t.members[i]].lo[axis];
    }
    std::sort(his.begin(), his.end());
    std::sort(los.begin(), los.end());
    // At most `to_left` his lie below his[to_left]; at most `to_right`
    // los above los[m - to_right - 1].
    SlotSplit s;
    s.left_below = to_left == 0 ? -kInfinity : to_left >= m ? kInfinity : his[to_left];
    s.right_above = to_right == 0 ? kInfinity : to_right >= m ? -kInfinity : los[m - to_right - 1];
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

}  // namespace treeray

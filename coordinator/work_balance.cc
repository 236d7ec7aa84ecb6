#include "coordinator/work_balance.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace treeray {
namespace {

// Masses are K * weight + B: B bounds a slot's elements (its mass is about
// the even share's, and no box weighs less than B) to (K + B) / B =
// kMaxShareFactor times the even share; K sets how finely work is told
// apart.
constexpr double kWorkMass = 8.0;
constexpr double kBaseMass = kWorkMass / (WorkBalance::kMaxShareFactor - 1.0);
// Beyond this a weight tells no more: its box alone outweighs a slot.
constexpr double kMaxWeight = 1e6;
constexpr double kMinWeight = 1e-3;
// A frame's modelled speedup varies by a few per cent from run to run.
constexpr double kNoise = 0.95;
// How far a frame moves the weights towards fitting its CPU, in log: part
// of a slot's CPU does not move with its boxes (its copies' tests, its
// hops), so a full step overshoots and the plans swing from frame to frame.
// On the 1M mesh at N = 15 (tests/bench/README.md), 0.7 against 1 left the
// busiest slot 0.80x the CPU (0.94x at N = 63, 1.07x at N = 7); 0.5 and
// below stop early, every step too small to promise kMinGain.
constexpr double kWeightStep = 0.7;

}  // namespace

void WorkBalance::Placed(std::shared_ptr<const BoxSample> sample, const PlacementPlan& plan,
                         const Vec3& eye, uint64_t version, uint64_t revision) {
  if (sample != sample_ || version != version_) {
    sample_ = std::move(sample);
    boxes_ = sample_ ? sample_->Boxes() : std::vector<Box>{};
    // Before any frame, a box weighs what it covers of the eye's view (the
    // solid angle of its bounding sphere): what primary rays and their
    // hits cost, as far as a box can tell. The slots' CPU then corrects
    // it; without it a slot's boxes would all start alike, and telling
    // its busy part from its idle one would take many frames.
    weights_.resize(boxes_.size());
    double sum = 0;
    for (size_t i = 0; i < boxes_.size(); ++i) {
      const double r = 0.5 * glm::length(boxes_[i].hi - boxes_[i].lo);
      const double d = std::max(glm::length(boxes_[i].Center() - eye), r);
      weights_[i] = d > 0 ? (r / d) * (r / d) : 1.0;
      sum += weights_[i];
    }
    const double scale = sum > 0 ? static_cast<double>(boxes_.size()) / sum : 1.0;
    for (double& w : weights_) w = std::max(w * scale, kMinWeight);
    best_.reset();
    settled_ = false;
  }
  slots_ = plan.slot_count();
  plan_ = plan;
  slot_of_.resize(boxes_.size());
  for (size_t i = 0; i < boxes_.size(); ++i) slot_of_[i] = plan.SlotOf(boxes_[i]);
  version_ = version;
  revision_ = revision;
}

std::vector<uint32_t> WorkBalance::Masses() const {
  std::vector<uint32_t> masses(weights_.size());
  for (size_t i = 0; i < weights_.size(); ++i)
    masses[i] = static_cast<uint32_t>(
        std::llround(kWorkMass * std::min(weights_[i], kMaxWeight) + kBaseMass));
  return masses;
}

double WorkBalance::Speedup(const std::vector<Slot>& slot_of) const {
  std::vector<double> work(slots_ + 1, base_);
  work[0] = 0;
  for (size_t i = 0; i < weights_.size(); ++i) work[slot_of[i]] += weights_[i];
  const double sum = std::accumulate(work.begin(), work.end(), 0.0);
  const double max = *std::max_element(work.begin(), work.end());
  return max > 0 ? sum / max : 1.0;
}

std::vector<double> WorkBalance::IssueShares(const FrameStats& stats,
                                             const std::vector<double>& now) {
  const size_t n = stats.per_slot.size();
  const double free_cpu = ElementFreeCpu(stats);
  if (n < 2 || !(free_cpu > 0)) return {};
  std::vector<double> shares = now.size() == n ? now : std::vector<double>(n, 1.0 / n);
  double mean = 0;
  for (const SlotCounters& s : stats.per_slot) mean += s.slot_cpu_seconds / n;
  double sum = 0;
  for (size_t k = 0; k < n; ++k) {
    const double shed = stats.per_slot[k].slot_cpu_seconds - mean;
    shares[k] = std::max(0.0, shares[k] - 0.5 * shed / (free_cpu * n));
    sum += shares[k];
  }
  if (!(sum > 0)) return {};
  for (double& s : shares) s /= sum;
  return shares;
}

double WorkBalance::ElementFreeCpu(const FrameStats& stats) {
  // Least squares of CPU on hits shaded over the slots; its intercept is
  // what a slot spends with no hit.
  const double n = static_cast<double>(stats.per_slot.size());
  double sh = 0, sc = 0, shh = 0, shc = 0, min_cpu = kInfinity;
  for (const SlotCounters& s : stats.per_slot) {
    const double h = static_cast<double>(s.trace.hits), c = s.slot_cpu_seconds;
    sh += h;
    sc += c;
    shh += h * h;
    shc += h * c;
    min_cpu = std::min(min_cpu, c);
  }
  const double var = shh - sh * sh / n;
  if (!(var > 0)) return 0;
  const double slope = (shc - sh * sc / n) / var;
  const double intercept = (sc - slope * sh) / n;
  // A fit that says more than the idlest slot spent, or less than
  // nothing, tells nothing about the rest: the slots' CPU is then
  // all the elements'.
  if (!(slope > 0) || !(intercept > 0) || intercept > min_cpu) return 0;
  return intercept;
}

std::optional<WorkBalance::Proposal> WorkBalance::AfterFrame(const FrameStats& stats,
                                                             uint64_t version, uint64_t revision,
                                                             uint64_t capacity, double min_gain) {
  if (!sample_ || boxes_.empty() || version != version_ || revision != revision_ ||
      stats.per_slot.size() != slots_ || slots_ < 2)
    return std::nullopt;
  if (settled_) return std::nullopt;
  // The frames measure the plans, not the weights: a plan that measures
  // worse than the best so far (past the CPU clocks' noise) sends the
  // scene back to the best, and balancing stops there.
  const double measured = ModelledSpeedup(stats);
  if (best_ && measured < kNoise * best_->measured) {
    settled_ = true;
    Proposal back{best_->plan};
    back.speedup_now = measured;
    back.speedup_new = best_->measured;
    return back;
  }
  if (!best_ || measured > best_->measured) best_ = Best{plan_, measured};
  // What each slot spent on its elements: its CPU less what any slot
  // spends without them.
  const double free_cpu = ElementFreeCpu(stats);
  std::vector<double> held(slots_ + 1, 0.0), spent(slots_ + 1, 0.0);
  for (size_t i = 0; i < boxes_.size(); ++i) held[slot_of_[i]] += weights_[i];
  for (Slot k = 1; k <= slots_; ++k)
    spent[k] = std::max(0.0, stats.per_slot[k - 1].slot_cpu_seconds - free_cpu);
  // A hit found in a copy of an ancestor's set is shaded where it was
  // found, so its work counts as the finding slot's: moving that element
  // down the same path would not move its work. Each slot's CPU is
  // spread over its boxes in proportion to their weights so far: the
  // weights keep what earlier frames (and the view) told about where in
  // a slot the work lies, and move towards adding up to it (kWeightStep).
  double cpu = 0;
  for (Slot k = 1; k <= slots_; ++k) cpu += held[k] > 0 ? spent[k] : 0;
  if (!(cpu > 0)) return std::nullopt;
  for (size_t i = 0; i < boxes_.size(); ++i) {
    const Slot k = slot_of_[i];
    weights_[i] *= std::pow(spent[k] / held[k], kWeightStep);
  }
  // Mean 1 again (the masses' scale). A box whose slot spent nothing on
  // its elements keeps a little weight, so that a later frame can still
  // tell its work from its neighbours'.
  const double scale = static_cast<double>(boxes_.size()) / cpu;
  for (double& w : weights_) w = std::max(w * scale, kMinWeight);
  base_ = free_cpu * scale;
  Proposal p{PlacementPlan::FromSample(*sample_, slots_, capacity, Masses())};
  std::vector<Slot> slot_of(boxes_.size());
  for (size_t i = 0; i < boxes_.size(); ++i) slot_of[i] = p.plan.SlotOf(boxes_[i]);
  p.speedup_now = Speedup(slot_of_);
  p.speedup_new = Speedup(slot_of);
  if (p.speedup_new < min_gain * p.speedup_now) return std::nullopt;
  return p;
}

}  // namespace treeray

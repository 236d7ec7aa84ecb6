// Work-aware balancing: a weight for each sampled box of the placed scene,
// fitted to the CPU each slot spent in the frames so far, and the
// placement plan those weights call for when it would spread the work
// better than the plan in force. Weights only move boundaries: every
// element is still placed once by the interval rules, and no image
// changes. A slot keeps at most kMaxShareFactor times the even share of
// elements, so that memory stays balanced to that factor (and each node's
// --memory is checked as for any plan).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "cluster/frame_stats.h"
#include "common/placement_plan.h"

namespace treeray {

class WorkBalance {
 public:
  static constexpr double kMaxShareFactor = 3.0;
  // A new plan is proposed when it would make the modelled speedup at
  // least this much better, under the weights fitted so far.
  static constexpr double kMinGain = 1.05;

  // What a plan would do with the work the weights predict.
  struct Proposal {
    PlacementPlan plan;
    double speedup_now = 1;  // the plan in force (the slots' element CPU)
    double speedup_new = 1;  // the proposed one
  };

  // The plan now in force: scene `version`'s elements placed from
  // `sample` (boxes in the frame's coordinates, the camera at `eye`),
  // leaving the layout at `revision`. A new sample's weights start from
  // the view; they are kept when the same scene is placed again.
  void Placed(std::shared_ptr<const BoxSample> sample, const PlacementPlan& plan, const Vec3& eye,
              uint64_t version, uint64_t revision);
  // Fits the weights to a frame's per-slot CPU and proposes a plan with
  // `capacity`; nothing when the frame was not traced on the plan in
  // force (`version` or `revision` differ: an edit moved elements since),
  // measured nothing, or the gain is under kMinGain. When the frame
  // measured clearly worse than the best plan so far, that plan, and no
  // proposal after it for this sample.
  // Each slot's next share of the runs of primaries (index = slot - 1),
  // from a frame traced with shares `now` (empty: even): a slot that spent
  // more than the mean issues fewer. Issuing at an even share costs about
  // ElementFreeCpu, so a share moves by the CPU to shed over that, halfway;
  // empty when the frame tells nothing.
  static std::vector<double> IssueShares(const FrameStats& stats, const std::vector<double>& now);
  // The CPU a slot spends whatever elements it holds (its share of the
  // primaries, their tests against the copies, its streams), from how the
  // frame's CPU went with the hits each slot shaded; 0 when the fit says
  // nothing.
  static double ElementFreeCpu(const FrameStats& stats);
  std::optional<Proposal> AfterFrame(const FrameStats& stats, uint64_t version, uint64_t revision,
                                     uint64_t capacity, double min_gain = kMinGain);

 private:
  // Each box's mass for PlacementPlan::FromSample.
  std::vector<uint32_t> Masses() const;
  // Σ work / the busiest slot's, for boxes in `slot_of`.
  double Speedup(const std::vector<Slot>& slot_of) const;

  struct Best {
    PlacementPlan plan;
    double measured = 0;  // its frame's ModelledSpeedup
  };
  std::shared_ptr<const BoxSample> sample_;
  PlacementPlan plan_;  // in force
  std::optional<Best> best_;
  bool settled_ = false;         // sent back to the best: no more proposals
  std::vector<Box> boxes_;       // sample_->Boxes()
  std::vector<double> weights_;  // mean 1
  double base_ = 0;              // ElementFreeCpu, in weights' units
  std::vector<Slot> slot_of_;    // each box's slot in the plan in force
  Slot slots_ = 0;
  uint64_t version_ = 0, revision_ = 0;
};

}  // namespace treeray

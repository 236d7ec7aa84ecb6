#include "coordinator/activity.h"

#include <algorithm>

namespace treeray {

Activity ActivityLog::Get() const {
  absl::MutexLock lock(&mu_);
  return activity_;
}

void ActivityLog::Record(const char* step, const absl::Status& status, double seconds,
                         const FrameResult* frame) {
  absl::MutexLock lock(&mu_);
  Activity::Step& s = std::string(step) == "frame"       ? activity_.frames
                      : std::string(step) == "placement" ? activity_.placements
                                                         : activity_.edits;
  ++s.count;
  s.seconds += seconds;
  if (!status.ok()) ++activity_.errors[{step, absl::StatusCodeToString(status.code())}];
  if (frame != nullptr) {
    activity_.trace_seconds += frame->stats.trace_seconds;
    activity_.last = frame->stats;
  }
}

void ActivityLog::RecordImage(const Image& image, int pass, int passes) {
  if (!keep_latest_image_) return;
  auto copy = std::make_shared<const Image>(image);
  absl::MutexLock lock(&mu_);
  activity_.image = std::move(copy);
  activity_.pass = pass;
  activity_.passes = passes;
  ++activity_.image_version;
}

void ActivityLog::RecordRows(const ImageRows& r) {
  if (!keep_latest_image_) return;
  if (r.first_row == 0) {
    preview_step_ = std::max(1, (std::max(r.width, r.height) + kPreviewSide - 1) / kPreviewSide);
    preview_ = std::make_shared<Image>((r.width + preview_step_ - 1) / preview_step_,
                                       (r.height + preview_step_ - 1) / preview_step_);
  }
  if (!preview_) return;
  for (int y = r.first_row; y < r.first_row + r.rows; ++y) {
    if (y % preview_step_ != 0) continue;
    const Vec3* row = r.pixels + static_cast<size_t>(y - r.first_row) * r.width;
    for (int x = 0; x < r.width; x += preview_step_)
      preview_->at(x / preview_step_, y / preview_step_) = row[x];
  }
  if (r.first_row + r.rows < r.height) return;
  std::shared_ptr<const Image> done = std::move(preview_);
  absl::MutexLock lock(&mu_);
  activity_.image = std::move(done);
  activity_.pass = activity_.passes = 1;
  ++activity_.image_version;
}

}  // namespace treeray

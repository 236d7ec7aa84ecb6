#include "coordinator/activity.h"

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

}  // namespace treeray

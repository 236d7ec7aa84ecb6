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
  const uint64_t width = static_cast<uint64_t>(r.width);
  RecordPixels(PixelSpan{r.width, r.height, static_cast<uint64_t>(r.first_row) * width,
                         static_cast<uint64_t>(r.rows) * width, r.pixels});
  if (r.first_row + r.rows >= r.height) ShowPreview(1, 1);
}

void ActivityLog::RecordPixels(const PixelSpan& p) {
  if (!keep_latest_image_ || p.width < 1 || p.height < 1) return;
  const int step = std::max(1, (std::max(p.width, p.height) + kPreviewSide - 1) / kPreviewSide);
  const int w = (p.width + step - 1) / step, h = (p.height + step - 1) / step;
  // A frame of another size starts a new copy; one of the same size
  // paints over the last (a pass's pixels over the pass before).
  if (!preview_ || preview_step_ != step || preview_->width != w || preview_->height != h) {
    preview_step_ = step;
    preview_ = std::make_shared<Image>(w, h);
  }
  const uint64_t width = static_cast<uint64_t>(p.width);
  for (uint64_t i = 0; i < p.count; ++i) {
    const uint64_t pixel = p.first_pixel + i;
    const uint64_t x = pixel % width, y = pixel / width;
    if (x % step != 0 || y % step != 0) continue;
    preview_->at(static_cast<int>(x) / step, static_cast<int>(y) / step) = p.pixels[i];
  }
}

void ActivityLog::ShowPreview(int pass, int passes) {
  if (!keep_latest_image_ || !preview_) return;
  auto shown = std::make_shared<const Image>(*preview_);
  absl::MutexLock lock(&mu_);
  activity_.image = std::move(shown);
  activity_.pass = pass;
  activity_.passes = passes;
  ++activity_.image_version;
}

}  // namespace treeray

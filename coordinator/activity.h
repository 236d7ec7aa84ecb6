// What the coordinator did since it started (Activity), as ActivityLog
// records it for /metrics and the web view.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "cluster/frame_stats.h"
#include "common/image.h"
#include "coordinator/frame_request.h"

namespace treeray {

// What the coordinator did since it started, for /metrics and the web
// view: counts and seconds of frames, placements and edits, failures by
// step and code, and the latest frame's figures and image (a progressive
// frame's after each pass).
struct Activity {
  struct Step {
    uint64_t count = 0;
    double seconds = 0;
  };
  Step frames, placements, edits;
  double trace_seconds = 0;
  std::map<std::pair<std::string, std::string>, uint64_t> errors;  // (step, code)
  std::optional<FrameStats> last;                                  // the latest frame that ended
  std::shared_ptr<const Image> image;  // the latest image, whole or a pass's
  int pass = 0, passes = 0;            // of that image
  uint64_t image_version = 0;          // grows with each image
};

// Thread-safe; every driver records its steps' ends here.
class ActivityLog {
 public:
  // `keep_latest_image`: keep a copy of each image (for the web view only).
  explicit ActivityLog(bool keep_latest_image) : keep_latest_image_(keep_latest_image) {}
  // A step's end ("frame", "placement" or "edit"), with the frame's figures.
  void Record(const char* step, const absl::Status& status, double seconds,
              const FrameResult* frame = nullptr);
  void RecordImage(const Image& image, int pass, int passes);
  // A frame's pixels as they pass (FrameRequest::on_rows, on_pixels) into
  // a copy at most kPreviewSide pixels on its longer side (every k-th pixel
  // of every k-th row), which ShowPreview makes the latest image; a
  // streamed frame's rows show it with their last row. Only the frame's
  // thread calls these.
  void RecordRows(const ImageRows& rows);
  void RecordPixels(const PixelSpan& pixels);
  void ShowPreview(int pass, int passes);
  static constexpr int kPreviewSide = 1024;
  Activity Get() const;

 private:
  const bool keep_latest_image_;
  std::shared_ptr<Image> preview_;  // the streamed frame's copy being filled
  int preview_step_ = 1;
  mutable absl::Mutex mu_;
  Activity activity_ ABSL_GUARDED_BY(mu_);
};

}  // namespace treeray

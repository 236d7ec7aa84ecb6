// A one-line progress bar with ETA on a terminal's stderr, shown only for
// renders that last longer than a second. (No Debian-packaged C++ progress
// library exists for bookworm; this is ~50 lines.)
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

#include "absl/synchronization/mutex.h"

namespace treeray {

class ProgressBar {
 public:
  explicit ProgressBar(std::string label);
  // Thread-safe; redraws at most ten times a second. `rays` (when given)
  // is shown as the rays traced so far.
  void Update(uint64_t done, uint64_t total, uint64_t rays = 0);
  // Clears the line if anything was drawn.
  void Finish();
  // A line of its own on stderr (e.g. "slot 4 lost at 41 %, ..."), above
  // the bar; always shown, terminal or not.
  void Say(const std::string& line);

 private:
  const std::string label_;
  const bool enabled_;
  const std::chrono::steady_clock::time_point start_;
  absl::Mutex mu_;
  std::chrono::steady_clock::time_point last_draw_ ABSL_GUARDED_BY(mu_);
  bool drawn_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace treeray

#include "cli/progress_bar.h"

#include <unistd.h>

#include <cstdio>

#include "absl/strings/str_format.h"

namespace treeray {

ProgressBar::ProgressBar(std::string label)
    : label_(std::move(label)),
      enabled_(isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

void ProgressBar::Update(uint64_t done, uint64_t total, uint64_t rays) {
  if (!enabled_ || total == 0) return;
  const auto now = std::chrono::steady_clock::now();
  absl::MutexLock lock(&mu_);
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  if (elapsed < 1.0 || now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  drawn_ = true;
  const double frac = static_cast<double>(done) / total;
  const int width = 30;
  const int filled = static_cast<int>(frac * width);
  const double eta = frac > 0 ? elapsed * (1 - frac) / frac : 0;
  std::string bar(filled, '#');
  bar.resize(width, '.');
  const std::string traced = rays > 0 ? absl::StrFormat("  %.2f Mrays", rays / 1e6) : "";
  std::fprintf(stderr, "\r%s [%s] %5.1f%% of pixels%s  %.1fs elapsed, ETA %.1fs ", label_.c_str(),
               bar.c_str(), 100 * frac, traced.c_str(), elapsed, eta);
  std::fflush(stderr);
}

void ProgressBar::Say(const std::string& line) {
  absl::MutexLock lock(&mu_);
  std::fprintf(stderr, "%s%s\n", drawn_ ? "\r\033[K" : "", line.c_str());
  std::fflush(stderr);
}

void ProgressBar::Finish() {
  absl::MutexLock lock(&mu_);
  if (drawn_) std::fprintf(stderr, "\r\033[K");
}

}  // namespace treeray

// A progressive frame's exact pixel sums between its passes, kept in an
// unlinked temporary file: the coordinator holds the sums of the strip it
// is adding to, not the frame's (a 7680 x 4320 frame's would take 2.1 GB).
#pragma once

#include <cstdint>
#include <memory>

#include "absl/status/statusor.h"
#include "common/exact_sum.h"

namespace treeray {

class PassSums {
 public:
  // Room for `pixels` sums, all zero; fails naming the temporary folder.
  static absl::StatusOr<std::unique_ptr<PassSums>> Create(uint64_t pixels);
  ~PassSums();
  PassSums(const PassSums&) = delete;
  PassSums& operator=(const PassSums&) = delete;

  // Adds the stored sums of pixels [first, first + count) to `sums`.
  absl::Status AddStored(uint64_t first, uint64_t count, ExactSum* sums) const;
  // Stores `sums` as those of pixels [first, first + count).
  absl::Status Store(uint64_t first, uint64_t count, const ExactSum* sums);

 private:
  PassSums(int fd, uint64_t pixels) : fd_(fd), pixels_(pixels) {}
  absl::Status CheckRange(uint64_t first, uint64_t count) const;

  const int fd_;
  const uint64_t pixels_;
};

}  // namespace treeray

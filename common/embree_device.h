// RAII ownership of an Embree device; Embree's error callback is turned into
// an absl::Status that callers collect after each Embree step.
#pragma once

#include <embree3/rtcore.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace treeray {

class EmbreeDevice {
 public:
  static absl::StatusOr<std::shared_ptr<EmbreeDevice>> Create(const std::string& config = "");
  ~EmbreeDevice();
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;

  RTCDevice get() const { return device_; }
  // The first error Embree reported since the last call, then clears it.
  absl::Status TakeError();
  // What Embree holds now and held at most (its buffers, BVHs and build
  // scratch), in bytes, from its memory monitor.
  int64_t bytes() const { return bytes_.load(std::memory_order_relaxed); }
  int64_t peak_bytes() const { return peak_bytes_.load(std::memory_order_relaxed); }

 private:
  EmbreeDevice() = default;
  static void OnError(void* user, RTCError code, const char* message);
  static bool OnMemory(void* user, ssize_t bytes, bool post);

  RTCDevice device_ = nullptr;
  absl::Mutex mu_;
  absl::Status error_ ABSL_GUARDED_BY(mu_);
  std::atomic<int64_t> bytes_{0};
  std::atomic<int64_t> peak_bytes_{0};
};

}  // namespace treeray

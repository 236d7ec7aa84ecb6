// RAII ownership of an Embree device; Embree's error callback is turned into
// an absl::Status that callers collect after each Embree step.
#pragma once

#include <memory>
#include <string>

#include <embree3/rtcore.h>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace treeray {

class EmbreeDevice {
 public:
  static absl::StatusOr<std::shared_ptr<EmbreeDevice>> Create(
      const std::string& config = "");
  ~EmbreeDevice();
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;

  RTCDevice get() const { return device_; }
  // The first error Embree reported since the last call, then clears it.
  absl::Status TakeError();

 private:
  EmbreeDevice() = default;
  static void OnError(void* user, RTCError code, const char* message);

  RTCDevice device_ = nullptr;
  absl::Mutex mu_;
  absl::Status error_ ABSL_GUARDED_BY(mu_);
};

}  // namespace treeray

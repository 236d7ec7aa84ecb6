#include "common/embree_device.h"

#include "absl/strings/str_cat.h"
#include "common/tsan_handoff.h"

namespace treeray {

absl::StatusOr<std::shared_ptr<EmbreeDevice>> EmbreeDevice::Create(const std::string& config) {
  std::shared_ptr<EmbreeDevice> d(new EmbreeDevice());
  d->device_ = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  if (d->device_ == nullptr)
    return absl::InternalError(
        absl::StrCat("embree: rtcNewDevice failed (error ", rtcGetDeviceError(nullptr), ")"));
  rtcSetDeviceErrorFunction(d->device_, &EmbreeDevice::OnError, d.get());
  rtcSetDeviceMemoryMonitorFunction(d->device_, &EmbreeDevice::OnMemory, d.get());
  HandoffRelease(d.get());  // OnMemory and OnError run on Embree's TBB workers
  return d;
}

EmbreeDevice::~EmbreeDevice() {
  if (device_ != nullptr) rtcReleaseDevice(device_);
}

void EmbreeDevice::OnError(void* user, RTCError code, const char* message) {
  auto* self = static_cast<EmbreeDevice*>(user);
  HandoffAcquire(self);
  absl::MutexLock lock(&self->mu_);
  if (self->error_.ok()) {
    auto st_code = code == RTC_ERROR_OUT_OF_MEMORY ? absl::StatusCode::kResourceExhausted
                                                   : absl::StatusCode::kInternal;
    self->error_ = absl::Status(st_code, absl::StrCat("embree error ", static_cast<int>(code), ": ",
                                                      message ? message : ""));
  }
}

bool EmbreeDevice::OnMemory(void* user, ssize_t bytes, bool) {
  auto* self = static_cast<EmbreeDevice*>(user);
  HandoffAcquire(self);
  const int64_t now = self->bytes_.fetch_add(bytes, std::memory_order_relaxed) + bytes;
  int64_t peak = self->peak_bytes_.load(std::memory_order_relaxed);
  while (now > peak &&
         !self->peak_bytes_.compare_exchange_weak(peak, now, std::memory_order_relaxed)) {
  }
  return true;  // never refuse: a node's capacity is enforced by placement
}

absl::Status EmbreeDevice::TakeError() {
  absl::MutexLock lock(&mu_);
  absl::Status st = error_;
  error_ = absl::OkStatus();
  return st;
}

}  // namespace treeray

#include "common/embree_device.h"

#include "absl/strings/str_cat.h"

namespace treeray {

absl::StatusOr<std::shared_ptr<EmbreeDevice>> EmbreeDevice::Create(
    const std::string& config) {
  std::shared_ptr<EmbreeDevice> d(new EmbreeDevice());
  d->device_ = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  if (d->device_ == nullptr)
    return absl::InternalError(absl::StrCat(
        "embree: rtcNewDevice failed (error ", rtcGetDeviceError(nullptr), ")"));
  rtcSetDeviceErrorFunction(d->device_, &EmbreeDevice::OnError, d.get());
  return d;
}

EmbreeDevice::~EmbreeDevice() {
  if (device_ != nullptr) rtcReleaseDevice(device_);
}

void EmbreeDevice::OnError(void* user, RTCError code, const char* message) {
  auto* self = static_cast<EmbreeDevice*>(user);
  absl::MutexLock lock(&self->mu_);
  if (self->error_.ok()) {
    auto st_code = code == RTC_ERROR_OUT_OF_MEMORY ? absl::StatusCode::kResourceExhausted
                                                   : absl::StatusCode::kInternal;
    self->error_ = absl::Status(st_code, absl::StrCat("embree error ", static_cast<int>(code),
                                                      ": ", message ? message : ""));
  }
}

absl::Status EmbreeDevice::TakeError() {
  absl::MutexLock lock(&mu_);
  absl::Status st = error_;
  error_ = absl::OkStatus();
  return st;
}

}  // namespace treeray

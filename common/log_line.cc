#include "common/log_line.h"

#include <cstdarg>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace treeray {

namespace {
LogFormat g_format = LogFormat::kText;
}  // namespace

void SetLogFormat(LogFormat format) { g_format = format; }

absl::Status SetLogFormat(const std::string& name) {
  if (name == "text")
    SetLogFormat(LogFormat::kText);
  else if (name == "json")
    SetLogFormat(LogFormat::kJson);
  else
    return absl::InvalidArgumentError(
        absl::StrCat("--log-format: '", name, "' is neither text nor json"));
  return absl::OkStatus();
}

std::string JsonLogLine(const std::string& time, const char* program, const std::string& message) {
  nlohmann::json j;
  j["time"] = time;
  j["program"] = program;
  j["level"] = absl::StartsWith(message, "error:") ? "error" : "info";
  j["message"] = message;
  // Bytes that are not UTF-8 (a peer's text) are replaced, not thrown on.
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

void LogF(const char* program, const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list again;
  va_copy(again, args);
  const int n = std::vsnprintf(nullptr, 0, format, args);
  va_end(args);
  std::vector<char> buf(static_cast<size_t>(n > 0 ? n : 0) + 1);
  std::vsnprintf(buf.data(), buf.size(), format, again);
  va_end(again);
  std::string message(buf.data());
  while (!message.empty() && message.back() == '\n') message.pop_back();
  std::string line =
      g_format == LogFormat::kJson
          ? JsonLogLine(absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::Now(), absl::UTCTimeZone()),
                        program, message)
          : absl::StrCat(program, ": ", message);
  line += '\n';
  std::fwrite(line.data(), 1, line.size(), stderr);  // one write: lines do not interleave
}

}  // namespace treeray

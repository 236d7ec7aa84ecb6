// One line per event on stderr, for the daemons: "program: message" as
// text (the default), or with `--log-format json` one JSON object per
// line ({"time", "program", "level", "message"}) for a log collector.
// Thread-safe; a line is written whole.
#pragma once

#include <string>

#include "absl/status/status.h"

namespace treeray {

enum class LogFormat { kText, kJson };
// Set once at startup, before any thread logs.
void SetLogFormat(LogFormat format);
absl::Status SetLogFormat(const std::string& name);  // "text" or "json"

// printf-style; a trailing newline is dropped. A message starting with
// "error:" logs at level error, else info.
void LogF(const char* program, const char* format, ...) __attribute__((format(printf, 2, 3)));

// The JSON line for one event (the json format's, without the newline).
std::string JsonLogLine(const std::string& time, const char* program, const std::string& message);

}  // namespace treeray

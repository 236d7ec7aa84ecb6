// Byte counts as flags take them: "1048576", "512M", "8G" (the suffixes
// K, M, G, T are powers of 1024).
#pragma once

#include <cctype>
#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace treeray {

inline absl::StatusOr<uint64_t> ParseByteCount(const std::string& given) {
  std::string text = given;
  uint64_t scale = 1;
  if (!text.empty()) {
    const char last = static_cast<char>(std::toupper(static_cast<unsigned char>(text.back())));
    const std::string units = "KMGT";
    if (const size_t at = units.find(last); at != std::string::npos) {
      scale = uint64_t{1} << (10 * (at + 1));
      text.pop_back();
    }
  }
  uint64_t n = 0;
  if (!absl::SimpleAtoi(text, &n) || n == 0 || n > UINT64_MAX / scale)
    return absl::InvalidArgumentError(
        absl::StrCat("'", given, "' is not a positive byte count (e.g. 4294967296 or 4G)"));
  return n * scale;
}

}  // namespace treeray

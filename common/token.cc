#include "common/token.h"

#include <fstream>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace treeray {

absl::StatusOr<std::string> ReadToken(const std::string& file, const std::string& flag) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrCat(flag, " ", file, ": cannot read"));
  std::string line;
  std::getline(in, line);
  const std::string token(absl::StripTrailingAsciiWhitespace(line));
  if (token.empty())
    return absl::InvalidArgumentError(
        absl::StrCat(flag, " ", file, ": no token on its first line"));
  return token;
}

bool SameToken(absl::string_view a, absl::string_view b) {
  if (a.size() != b.size()) return false;  // a token's length is no secret worth the trouble
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

bool AuthorizationCarries(absl::string_view header, absl::string_view token) {
  if (absl::StartsWith(header, "Bearer ")) return SameToken(header.substr(7), token);
  if (absl::StartsWith(header, "Basic ")) {
    std::string user_and_password;
    if (!absl::Base64Unescape(header.substr(6), &user_and_password)) return false;
    const size_t colon = user_and_password.find(':');
    return colon != std::string::npos &&
           SameToken(absl::string_view(user_and_password).substr(colon + 1), token);
  }
  return false;
}

}  // namespace treeray

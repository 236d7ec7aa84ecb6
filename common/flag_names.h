// Command-line flags may be spelled with dashes (--wait-for-node) as well
// as with Abseil's underscores (--wait_for_node): the names are rewritten
// before parsing. Values are left as they are.
#pragma once

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

namespace treeray {

// Rewrites argv's flag names in place (their storage kept in `storage`),
// up to a bare "--" that ends the flags.
inline void AcceptDashedFlagNames(int argc, char** argv, std::vector<std::string>& storage) {
  storage.reserve(argc);
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    if (std::strcmp(a, "--") == 0) break;
    if (a[0] != '-' || a[1] != '-') continue;
    std::string s(a);
    const size_t end = std::min(s.find('='), s.size());
    for (size_t c = 2; c < end; ++c)
      if (s[c] == '-') s[c] = '_';
    storage.push_back(std::move(s));
    argv[i] = storage.back().data();
  }
}

}  // namespace treeray

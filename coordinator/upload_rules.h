// What a scene or an edit sent to a coordinator may name and carry. The
// coordinator reads only the files an upload carried: a mesh name is a
// relative path without "..", and names are bounded in length and in
// number, so that no upload reads the coordinator's disk or grows it
// without bound. The CLI checks the same rules before it sends.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace treeray {

inline constexpr size_t kMaxUploadFiles = 4096;      // mesh files in one upload or edit
inline constexpr size_t kMaxUploadNameBytes = 4096;  // one file name
inline constexpr size_t kMaxUploadNamesBytes = 1
                                               << 20;  // the distinct names of one upload together
// What each chunk of an upload costs against --max-upload besides its data
// and its name: empty chunks are not free.
inline constexpr uint64_t kUploadChunkOverheadBytes = 64;

// OK when `name` may name a file of an upload: not empty, at most
// kMaxUploadNameBytes, relative, no ".." component, no NUL byte.
absl::Status CheckUploadName(absl::string_view name);

// `name` for a message: quoted, cut to 80 bytes (a name may be 4 KB).
std::string QuotedName(absl::string_view name);

}  // namespace treeray

#include "coordinator/pass_sums.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "absl/strings/str_cat.h"

namespace treeray {
namespace {

static_assert(std::is_trivially_copyable_v<ExactSum>, "sums are stored as their bytes");

std::string TempFolder() {
  const char* dir = std::getenv("TMPDIR");
  return dir != nullptr && *dir != '\0' ? dir : "/tmp";
}

}  // namespace

absl::StatusOr<std::unique_ptr<PassSums>> PassSums::Create(uint64_t pixels) {
  const std::string dir = TempFolder();
  // O_TMPFILE: the file has no name, so nothing is left behind however
  // the coordinator ends.
  const int fd = open(dir.c_str(), O_TMPFILE | O_RDWR | O_CLOEXEC, 0600);
  if (fd < 0)
    return absl::InternalError(absl::StrCat("render: cannot make a file for a progressive frame's ",
                                            "sums in ", dir, ": ", std::strerror(errno)));
  // Unwritten parts read as zeros: sparse until a pass stores them.
  if (ftruncate(fd, static_cast<off_t>(pixels * sizeof(ExactSum))) != 0) {
    const int e = errno;
    close(fd);
    return absl::ResourceExhaustedError(absl::StrCat("render: no room in ", dir, " for ", pixels,
                                                     " pixels' sums: ", std::strerror(e)));
  }
  return std::unique_ptr<PassSums>(new PassSums(fd, pixels));
}

PassSums::~PassSums() { close(fd_); }

absl::Status PassSums::CheckRange(uint64_t first, uint64_t count) const {
  if (first > pixels_ || count > pixels_ - first)
    return absl::InternalError(
        absl::StrCat("render: pixels ", first, "+", count, " outside a frame of ", pixels_));
  return absl::OkStatus();
}

namespace {

// Reads (`write` false) or writes `bytes` at `offset` of `fd`, through
// short transfers and interrupts.
absl::Status TransferAll(int fd, bool write, char* at, uint64_t bytes, uint64_t offset) {
  while (bytes > 0) {
    const ssize_t n = write ? pwrite(fd, at, bytes, static_cast<off_t>(offset))
                            : pread(fd, at, bytes, static_cast<off_t>(offset));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? std::strerror(errno) : (write ? "no room" : "short file");
      return write ? absl::ResourceExhaustedError(
                         absl::StrCat("render: writing a progressive frame's sums: ", why))
                   : absl::InternalError(
                         absl::StrCat("render: reading a progressive frame's sums: ", why));
    }
    at += n;
    offset += static_cast<uint64_t>(n);
    bytes -= static_cast<uint64_t>(n);
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status PassSums::AddStored(uint64_t first, uint64_t count, ExactSum* sums) const {
  if (absl::Status st = CheckRange(first, count); !st.ok()) return st;
  std::vector<ExactSum> stored(count);
  if (absl::Status st = TransferAll(fd_, /*write=*/false, reinterpret_cast<char*>(stored.data()),
                                    count * sizeof(ExactSum), first * sizeof(ExactSum));
      !st.ok())
    return st;
  for (uint64_t i = 0; i < count; ++i) sums[i].Add(stored[i]);
  return absl::OkStatus();
}

absl::Status PassSums::Store(uint64_t first, uint64_t count, const ExactSum* sums) {
  if (absl::Status st = CheckRange(first, count); !st.ok()) return st;
  // pwrite only reads the buffer.
  return TransferAll(fd_, /*write=*/true, const_cast<char*>(reinterpret_cast<const char*>(sums)),
                     count * sizeof(ExactSum), first * sizeof(ExactSum));
}

}  // namespace treeray

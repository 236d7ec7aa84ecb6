// The byte-level pieces of the packed record codecs (rays in cluster/ray_wire.cc,
// scene elements in cluster/scene_wire.cc): little-endian raw values,
// protobuf-style varints, and a reader whose every read is bounds-checked.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "common/geometry.h"

namespace treeray {

static_assert(std::endian::native == std::endian::little, "the record codecs write host order");

inline void PutVarint(std::string& out, uint64_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<char>(v | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<char>(v));
}
template <typename T>
inline void PutRaw(std::string& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}
inline void PutVec3(std::string& out, const Vec3& v, bool wide) {
  for (int i = 0; i < 3; ++i) {
    if (wide) {
      PutRaw<double>(out, v[i]);
    } else {
      PutRaw<float>(out, static_cast<float>(v[i]));
    }
  }
}

// Reads one batch's records; every read is bounds-checked.
class RecordReader {
 public:
  explicit RecordReader(const std::string& s) : p_(s.data()), end_(s.data() + s.size()) {}
  RecordReader(const char* data, size_t size) : p_(data), end_(data + size) {}
  bool done() const { return p_ == end_; }
  const char* position() const { return p_; }
  bool U8(uint8_t& v) {
    if (p_ == end_) return false;
    v = static_cast<uint8_t>(*p_++);
    return true;
  }
  bool Varint(uint64_t& v) {
    v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (p_ == end_) return false;
      const uint8_t b = static_cast<uint8_t>(*p_++);
      v |= static_cast<uint64_t>(b & 0x7f) << shift;
      if ((b & 0x80) == 0) return true;
    }
    return false;
  }
  bool Varint32(uint32_t& v) {
    uint64_t w = 0;
    if (!Varint(w) || w > 0xFFFFFFFFu) return false;
    v = static_cast<uint32_t>(w);
    return true;
  }
  template <typename T>
  bool Raw(T& v) {
    if (end_ - p_ < static_cast<ptrdiff_t>(sizeof(T))) return false;
    std::memcpy(&v, p_, sizeof(T));
    p_ += sizeof(T);
    return true;
  }
  bool Vec(Vec3& v, bool wide) {
    for (int i = 0; i < 3; ++i) {
      if (wide) {
        if (!Raw<double>(v[i])) return false;
      } else {
        float f = 0;
        if (!Raw<float>(f)) return false;
        v[i] = f;
      }
    }
    return true;
  }

 private:
  const char* p_;
  const char* end_;
};

}  // namespace treeray

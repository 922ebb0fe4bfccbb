// Text form of an Rng's full state (checkpoints' state.json, the opponent pool's file): the raw
// bytes of the object as lower-case hex, 2 * sizeof(Rng) characters. Only for files written and
// read by the same build on the same architecture (the layout is not portable).
#pragma once

#include <cstring>
#include <string>

#include "common/util/rng.h"

namespace cotrain {

inline std::string RngToHex(const Rng& r) {
  unsigned char buf[sizeof(Rng)];
  std::memcpy(buf, &r, sizeof(Rng));
  static const char* kHex = "0123456789abcdef";
  std::string s;
  for (unsigned char c : buf) {
    s += kHex[c >> 4];
    s += kHex[c & 15];
  }
  return s;
}

// False (and *r unchanged) unless s is exactly 2 * sizeof(Rng) lower-case hex digits.
inline bool RngFromHex(const std::string& s, Rng* r) {
  if (s.size() != 2 * sizeof(Rng)) return false;
  unsigned char buf[sizeof(Rng)];
  auto nib = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  };
  for (size_t i = 0; i < sizeof(Rng); ++i) {
    const int hi = nib(s[2 * i]), lo = nib(s[2 * i + 1]);
    if (hi < 0 || lo < 0) return false;
    buf[i] = static_cast<unsigned char>(hi * 16 + lo);
  }
  std::memcpy(static_cast<void*>(r), buf, sizeof(Rng));
  return true;
}

}  // namespace cotrain

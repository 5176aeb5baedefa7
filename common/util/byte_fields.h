// Fixed-offset little-endian fields of the binary wire formats (proto/*.md): plain memcpy, so alignment
// does not matter, and x86 and ARM are both little-endian. Digests are stored as 32 raw bytes.
#pragma once
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace envgrid {

template <class T>
void put_field(std::vector<uint8_t>& b, size_t off, T v) {
  std::memcpy(b.data() + off, &v, sizeof v);
}

template <class T>
T get_field(const std::vector<uint8_t>& b, size_t off) {
  T v;
  std::memcpy(&v, b.data() + off, sizeof v);
  return v;
}

inline void put_digest_field(std::vector<uint8_t>& b, size_t off, const std::string& hex) {
  if (hex.size() != 64) throw std::invalid_argument("digest '" + hex + "' is not 64 hex characters");
  for (size_t i = 0; i < 32; ++i) b[off + i] = uint8_t(std::stoi(hex.substr(2 * i, 2), nullptr, 16));
}

inline std::string get_digest_field(const std::vector<uint8_t>& b, size_t off) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  for (size_t i = 0; i < 32; ++i) {
    s += digits[b[off + i] >> 4];
    s += digits[b[off + i] & 15];
  }
  return s;
}

}  // namespace envgrid

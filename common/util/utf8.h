// Lengths of UTF-8 text in code points, as JSON Schema's minLength / maxLength count them (a byte count
// would refuse a 100-character name in a script of 3-byte characters that the contract admits).
#pragma once
#include <cstddef>
#include <string>

namespace envgrid {

inline size_t utf8_length(const std::string& text) {
  size_t n = 0;
  for (unsigned char c : text) n += (c & 0xC0) != 0x80;  // every byte but continuation bytes starts one
  return n;
}

}  // namespace envgrid

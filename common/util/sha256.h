// SHA-256 digests (OpenSSL), as lowercase hex: assets and outputs are named by them.
#pragma once
#include <string>
#include <vector>

namespace envgrid {

std::string sha256_hex(const void* data, size_t size);
// Throws std::runtime_error naming the file when it cannot be read.
std::string sha256_file(const std::string& path);
// Digest of several files, in order (a .gltf with its buffers and images).
std::string sha256_files(const std::vector<std::string>& paths);

}  // namespace envgrid

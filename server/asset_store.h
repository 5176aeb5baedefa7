// Content-addressed files on disk: DIR/ab/abcdef... named by SHA-256. Writes stream to a temporary
// file while hashing, are verified against the expected digest, fsynced and renamed into place, so a
// stored asset is always complete and correct. Storing the same bytes twice is a no-op.
#pragma once
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace envgrid {

class AssetStore {
 public:
  explicit AssetStore(std::string dir);
  bool has(const std::string& digest) const;
  std::optional<uint64_t> size(const std::string& digest) const;
  std::string path(const std::string& digest) const;

  // no_space: the file system is full (ENOSPC or EDQUOT); io_error: another failure (last_error() says).
  enum class PutResult { stored, already_present, digest_mismatch, too_large, no_space, io_error };
  // read(buffer_fn) must call buffer_fn(data, len) for each chunk and return false on a client error.
  PutResult put_stream(const std::string& digest, uint64_t max_bytes,
                       const std::function<bool(const std::function<bool(const char*, size_t)>&)>& read);
  PutResult put_bytes(const std::string& digest, const void* data, size_t size);
  std::vector<uint8_t> read(const std::string& digest, uint64_t max_bytes = uint64_t(1) << 32) const;
  bool writable() const;
  // Marks an asset as wanted now (its modification time): retention keeps recently wanted assets that no
  // job references yet (a submission between its uploads and its job).
  void touch(const std::string& digest) const;
  bool remove(const std::string& digest) const;
  // Every stored asset: digest, modification time (Unix seconds), size.
  void for_each(const std::function<void(const std::string&, double, uint64_t)>& fn) const;
  // The errno text of the last failed write (for the log).
  std::string last_error() const;

 private:
  PutResult keep_upload(const std::string& tmp, const std::string& digest, const unsigned char* md,
                        unsigned mdlen) const;
  std::string dir_;
  static thread_local int last_errno_;
};

}  // namespace envgrid

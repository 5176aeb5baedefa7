#include "server/asset_store.h"

#include <fcntl.h>
#include <openssl/evp.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "common/farm/frame_params.h"
#include "common/util/sha256.h"

namespace envgrid {
namespace fs = std::filesystem;

AssetStore::AssetStore(std::string dir) : dir_(std::move(dir)) { fs::create_directories(fs::path(dir_) / "tmp"); }

std::string AssetStore::path(const std::string& d) const { return (fs::path(dir_) / d.substr(0, 2) / d).string(); }

bool AssetStore::has(const std::string& d) const { return is_sha256_hex(d) && fs::exists(path(d)); }

std::optional<uint64_t> AssetStore::size(const std::string& d) const {
  if (!has(d)) return std::nullopt;
  std::error_code ec;
  auto s = fs::file_size(path(d), ec);
  if (ec) return std::nullopt;
  return s;
}

thread_local int AssetStore::last_errno_ = 0;

std::string AssetStore::last_error() const { return std::strerror(last_errno_); }

void AssetStore::touch(const std::string& d) const {
  if (!has(d)) return;
  std::error_code ec;
  fs::last_write_time(path(d), fs::file_time_type::clock::now(), ec);
}

bool AssetStore::remove(const std::string& d) const {
  std::error_code ec;
  return has(d) && fs::remove(path(d), ec);
}

void AssetStore::for_each(const std::function<void(const std::string&, double, uint64_t)>& fn) const {
  std::error_code ec;
  for (fs::directory_iterator shard(dir_, ec), end; !ec && shard != end; shard.increment(ec)) {
    const std::string prefix = shard->path().filename().string();
    if (prefix.size() != 2 || !shard->is_directory(ec)) continue;  // skips tmp/
    for (fs::directory_iterator it(shard->path(), ec), e2; !ec && it != e2; it.increment(ec)) {
      const std::string d = it->path().filename().string();
      if (!is_sha256_hex(d) || d.compare(0, 2, prefix) != 0) continue;
      std::error_code ec2;
      const auto mtime = fs::last_write_time(it->path(), ec2);
      const auto bytes = fs::file_size(it->path(), ec2);
      if (ec2) continue;
      const double unix_seconds =
          std::chrono::duration<double>(std::chrono::file_clock::to_sys(mtime).time_since_epoch()).count();
      fn(d, unix_seconds, uint64_t(bytes));
    }
  }
}

bool AssetStore::writable() const {
  std::string probe = (fs::path(dir_) / "tmp" / ".probe").string();
  int fd = ::open(probe.c_str(), O_CREAT | O_WRONLY | O_TRUNC, 0600);
  if (fd < 0) return false;
  ::close(fd);
  ::unlink(probe.c_str());
  return true;
}

AssetStore::PutResult AssetStore::put_stream(
    const std::string& digest, uint64_t max_bytes,
    const std::function<bool(const std::function<bool(const char*, size_t)>&)>& read) {
  static std::atomic<uint64_t> counter{0};
  if (!is_sha256_hex(digest)) return PutResult::digest_mismatch;
  std::string tmp =
      (fs::path(dir_) / "tmp" / (digest + "." + std::to_string(::getpid()) + "." + std::to_string(counter++))).string();
  auto failed = [](int err) {
    last_errno_ = err;
    return err == ENOSPC || err == EDQUOT ? PutResult::no_space : PutResult::io_error;
  };
  int fd = ::open(tmp.c_str(), O_CREAT | O_WRONLY | O_TRUNC, 0600);
  if (fd < 0) return failed(errno);
  int write_errno = 0;
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
  uint64_t total = 0;
  bool too_large = false, io_ok = true;
  bool ok = read([&](const char* data, size_t len) {
    total += len;
    if (total > max_bytes) {
      too_large = true;
      return false;
    }
    EVP_DigestUpdate(ctx, data, len);
    size_t off = 0;
    while (off < len) {
      ssize_t w = ::write(fd, data + off, len - off);
      if (w <= 0) {
        write_errno = w < 0 ? errno : ENOSPC;  // a write of 0 bytes to a regular file: no room
        io_ok = false;
        return false;
      }
      off += size_t(w);
    }
    return true;
  });
  unsigned char md[32];
  unsigned int mdlen = 0;
  EVP_DigestFinal_ex(ctx, md, &mdlen);
  EVP_MD_CTX_free(ctx);
  bool synced = ::fsync(fd) == 0;
  if (!synced && write_errno == 0) write_errno = errno;
  if (::close(fd) != 0 && write_errno == 0) {
    synced = false;
    write_errno = errno;
  }
  auto cleanup = [&] { ::unlink(tmp.c_str()); };
  if (too_large) {
    cleanup();
    return PutResult::too_large;
  }
  if (!io_ok || !synced) {
    cleanup();
    return failed(write_errno);
  }
  if (!ok) {  // the client's body ended early or failed
    cleanup();
    last_errno_ = 0;
    return PutResult::io_error;
  }
  return keep_upload(tmp, digest, md, mdlen);
}

// The upload complete in `tmp`: moved to its place when it hashes to `digest` and is new, else dropped.
AssetStore::PutResult AssetStore::keep_upload(const std::string& tmp, const std::string& digest,
                                              const unsigned char* md, unsigned mdlen) const {
  static const char* hex = "0123456789abcdef";
  std::string got;
  for (unsigned i = 0; i < mdlen; ++i) {
    got += hex[md[i] >> 4];
    got += hex[md[i] & 15];
  }
  const bool stays = got == digest && !has(digest);
  std::error_code ec;
  if (stays) {
    fs::create_directories(fs::path(path(digest)).parent_path(), ec);
    if (!ec) fs::rename(tmp, path(digest), ec);
  }
  if (stays && !ec) return PutResult::stored;
  ::unlink(tmp.c_str());
  if (got != digest) return PutResult::digest_mismatch;
  if (!stays) return PutResult::already_present;
  last_errno_ = ec.value();
  return ec.value() == ENOSPC || ec.value() == EDQUOT ? PutResult::no_space : PutResult::io_error;
}

AssetStore::PutResult AssetStore::put_bytes(const std::string& digest, const void* data, size_t size) {
  return put_stream(digest, UINT64_MAX, [&](const std::function<bool(const char*, size_t)>& sink) {
    return sink(static_cast<const char*>(data), size);
  });
}

std::vector<uint8_t> AssetStore::read(const std::string& digest, uint64_t max_bytes) const {
  auto s = size(digest);
  if (!s) throw std::runtime_error("asset " + digest + " is not stored");
  if (*s > max_bytes) throw std::runtime_error("asset " + digest + " is too large");
  std::vector<uint8_t> b(*s);
  std::ifstream f(path(digest), std::ios::binary);
  f.read(reinterpret_cast<char*>(b.data()), std::streamsize(b.size()));
  if (!f) throw std::runtime_error("asset " + digest + ": read failed");
  return b;
}

}  // namespace envgrid

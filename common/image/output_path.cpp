#include "common/image/output_path.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <system_error>

namespace envgrid {

namespace fs = std::filesystem;

namespace {

std::string folder_of(const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

// A file created and removed in the folder: the one check that holds for permissions, read-only
// mounts and ACLs alike (access(2) answers for the real uid, and root passes it everywhere).
void check_writable(const std::string& folder, const std::string& path, const std::string& what) {
  const std::string probe = (fs::path(folder) / (".envgrid-write-check-" + std::to_string(getpid()))).string();
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
  if (fd < 0)
    throw std::runtime_error(what + " " + path + ": folder " + folder + " is not writable (" + std::strerror(errno) +
                             ")");
  ::close(fd);
  ::unlink(probe.c_str());
}

}  // namespace

uint64_t exr_size_bound(int width, int height) {
  return uint64_t(std::max(width, 0)) * uint64_t(std::max(height, 0)) * 6u * 4u + (1u << 16);
}

void check_output_extension(const std::string& path, const std::string& extension, const std::string& what) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  std::error_code ec;
  if (ext != extension && !fs::is_directory(path, ec))
    throw std::runtime_error(what + " " + path + ": not a " + extension + " file name (the format goes by it)");
}

void prepare_output_path(const std::string& path, uint64_t bytes, const std::string& what) {
  if (path.empty()) throw std::runtime_error(what + ": the path is empty");
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw std::runtime_error(what + " " + path + ": is a folder, not a file name");
  const std::string folder = folder_of(path);
  if (!fs::exists(folder, ec)) {
    fs::create_directories(folder, ec);
    if (ec)
      throw std::runtime_error(what + " " + path + ": cannot create folder " + folder + " (" + ec.message() + ")");
  } else if (!fs::is_directory(folder, ec)) {
    throw std::runtime_error(what + " " + path + ": " + folder + " is not a folder");
  }
  check_writable(folder, path, what);
  const fs::space_info space = fs::space(folder, ec);
  if (!ec && space.available < bytes)
    throw std::runtime_error(what + " " + path + ": folder " + folder + " has " + std::to_string(space.available) +
                             " bytes free, the image needs up to " + std::to_string(bytes));
}

std::string unsaved_output_path(const std::string& path, int attempt) {
  const std::string file = fs::path(path).filename().string();
  if (attempt == 0) return "envgrid-unsaved-" + file;
  std::error_code ec;
  const fs::path temp = fs::temp_directory_path(ec);
  return ((ec ? fs::path("/tmp") : temp) / ("envgrid-unsaved-" + std::to_string(getpid()) + "-" + file)).string();
}

void write_or_keep(const std::string& path, const std::function<void(const std::string&)>& write) {
  std::string first;
  try {
    write(path);
    return;
  } catch (const std::exception& e) {
    first = e.what();
  }
  std::string failures;
  for (int attempt = 0; attempt < 2; ++attempt) {
    const std::string fallback = unsaved_output_path(path, attempt);
    try {
      write(fallback);
    } catch (const std::exception& e) {
      failures += "; " + fallback + ": " + e.what();
      continue;
    }
    throw std::runtime_error(first + "; the image is kept at " + fs::absolute(fallback).string());
  }
  throw std::runtime_error(first + "; the image could not be kept either" + failures);
}

}  // namespace envgrid

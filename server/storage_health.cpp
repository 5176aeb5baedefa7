#include "server/storage_health.h"

#include <filesystem>

#include "common/util/log.h"
#include "server/job_store.h"

namespace envgrid {

namespace fs = std::filesystem;

StorageHealth::StorageHealth(std::string state_dir, uint64_t min_free_bytes)
    : state_dir_(std::move(state_dir)), min_free_bytes_(min_free_bytes) {}

uint64_t StorageHealth::free_bytes() const {
  std::error_code ec;
  const auto space = fs::space(state_dir_, ec);
  return ec ? 0 : uint64_t(space.available);
}

void StorageHealth::failed(const std::string& why) {
  std::lock_guard<std::mutex> lock(failing_mutex_);
  const double now = now_seconds();
  if (failing_since_ == 0) failing_since_ = now;
  if (now - logged_at_ < 60) return;
  logged_at_ = now;
  log_error("storage failing: requests that write are refused", {{"state_dir", state_dir_},
                                                                 {"reason", why},
                                                                 {"free_bytes", std::to_string(free_bytes())},
                                                                 {"since_s", std::to_string(now - failing_since_)}});
}

void StorageHealth::ok() {
  std::lock_guard<std::mutex> lock(failing_mutex_);
  if (failing_since_ == 0) return;
  log_info("storage writable again",
           {{"state_dir", state_dir_}, {"failed_for_s", std::to_string(now_seconds() - failing_since_)}});
  failing_since_ = logged_at_ = 0;
}

std::string StorageHealth::no_room_for(uint64_t incoming) const {
  const uint64_t free = free_bytes();
  if (free >= min_free_bytes_ && free - min_free_bytes_ >= incoming) return "";
  return "state folder " + state_dir_ + " has " + std::to_string(free) + " bytes free, " +
         (incoming > 0 ? "not enough for " + std::to_string(incoming) + " more above " : "below ") +
         "--min-free-bytes " + std::to_string(min_free_bytes_) + ": free space on the server";
}

StorageHealth::Sizes StorageHealth::sizes() {
  std::lock_guard<std::mutex> lock(sizes_mutex_);
  const auto now = std::chrono::steady_clock::now();
  std::error_code ec;
  if (sizes_at_ == std::chrono::steady_clock::time_point{} || now - sizes_at_ > std::chrono::seconds(30)) {
    Sizes s;
    for (const char* name : {"state.sqlite", "state.sqlite-wal", "state.sqlite-journal"}) {
      const auto n = fs::file_size(fs::path(state_dir_) / name, ec);
      if (!ec) s.database += n;
    }
    for (fs::recursive_directory_iterator it(fs::path(state_dir_) / "assets", ec), end; !ec && it != end;
         it.increment(ec)) {
      if (!it->is_regular_file(ec)) continue;
      const auto n = it->file_size(ec);
      if (!ec) {
        s.assets += n;
        ++s.asset_files;
      }
    }
    cached_sizes_ = s;
    sizes_at_ = now;
  }
  cached_sizes_.free = free_bytes();
  return cached_sizes_;
}

}  // namespace envgrid

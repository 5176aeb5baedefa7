// The state folder's health: its free space, whether writes fail (logged once, then at most once a
// minute while it goes on, not once per refused request) and its sizes for /metrics.
#pragma once
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace envgrid {

class StorageHealth {
 public:
  StorageHealth(std::string state_dir, uint64_t min_free_bytes);
  uint64_t free_bytes() const;
  void failed(const std::string& why);
  void ok();
  // Empty when there is room for `incoming` more bytes above min_free_bytes, else why not.
  std::string no_room_for(uint64_t incoming) const;

  // The database (with its journal), the assets (a walk of the store, cached for 30 s so that scrapes
  // of a large store stay cheap) and the free space.
  struct Sizes {
    uint64_t database = 0, assets = 0, asset_files = 0, free = 0;
  };
  Sizes sizes();

 private:
  std::string state_dir_;
  uint64_t min_free_bytes_;
  std::mutex failing_mutex_;
  double failing_since_ = 0, logged_at_ = 0;
  std::mutex sizes_mutex_;
  Sizes cached_sizes_;
  std::chrono::steady_clock::time_point sizes_at_{};
};

}  // namespace envgrid

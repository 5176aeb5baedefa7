// The server's hold on its state folder: an exclusive lock for the process's lifetime, so that a second
// server on the same folder (two lease tables, two retention sweeps over one database) is refused,
// naming the owner, instead of serving beside it (issue 25). The kernel drops the lock when the process
// ends, however it ends, so a killed server's restart is not refused.
#pragma once
#include <string>

namespace envgrid {

class StateDirLock {
 public:
  // Creates the folder when missing and takes STATE/server.lock (flock, not inherited by the local
  // workers it starts); throws std::runtime_error naming the folder and the holder's pid when taken.
  explicit StateDirLock(const std::string& state_dir);
  ~StateDirLock();
  StateDirLock(const StateDirLock&) = delete;
  StateDirLock& operator=(const StateDirLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace envgrid

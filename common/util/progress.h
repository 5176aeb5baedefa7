// A terminal progress bar (on a TTY) or sparse log lines (otherwise) for long work.
#pragma once
#include <chrono>
#include <string>

namespace envgrid {

class ProgressBar {
 public:
  enum class Mode { bar, log, silent };
  ProgressBar(std::string label, Mode mode);
  void update(size_t done, size_t total);
  void finish();

 private:
  std::string label_;
  Mode mode_;
  bool finished_ = false;
  int last_logged_decile_ = -1;
  size_t last_done_ = 0, last_total_ = 0;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace envgrid

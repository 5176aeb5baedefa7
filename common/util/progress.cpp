#include "common/util/progress.h"

#include <cstdio>

#include "common/util/log.h"

namespace envgrid {

ProgressBar::ProgressBar(std::string label, Mode mode)
    : label_(std::move(label)), mode_(mode), start_(std::chrono::steady_clock::now()) {}

void ProgressBar::update(size_t done, size_t total) {
  if (finished_ || total == 0 || mode_ == Mode::silent) return;
  last_done_ = done;
  last_total_ = total;
  double frac = double(done) / double(total);
  double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  double eta = done > 0 ? elapsed * (1 - frac) / frac : 0;
  if (mode_ == Mode::bar) {
    const int width = 40;
    int filled = int(frac * width);
    std::string bar(size_t(filled), '#');
    bar.resize(width, '.');
    std::fprintf(stderr, "\r%s [%s] %5.1f%% %zu/%zu  %.1fs elapsed  ETA %.1fs ", label_.c_str(), bar.c_str(),
                 100 * frac, done, total, elapsed, eta);
    std::fflush(stderr);
  } else {
    int decile = int(frac * 10);
    if (decile > last_logged_decile_) {
      last_logged_decile_ = decile;
      log_info("progress", {{"task", label_},
                            {"done", std::to_string(done)},
                            {"total", std::to_string(total)},
                            {"eta_s", std::to_string(int(eta + 0.5))}});
    }
  }
}

void ProgressBar::finish() {
  if (finished_) return;
  finished_ = true;
  if (mode_ == Mode::bar) std::fprintf(stderr, "\n");
}

}  // namespace envgrid

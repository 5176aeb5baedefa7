#include "common/util/parallel.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace envgrid {

int resolve_threads(int threads) {
  return threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
}

void parallel_for(size_t count, int threads, const std::function<void(size_t, int)>& body,
                  const std::function<void(size_t, size_t)>& progress) {
  threads = resolve_threads(threads);
  std::atomic<size_t> next{0}, done{0};
  std::atomic<bool> failed{false};
  std::mutex mutex;
  std::condition_variable finished;  // wakes the progress loop at the end, not at its next 100 ms tick
  std::exception_ptr failure;
  auto work = [&](int thread) {
    try {
      for (size_t i; (i = next.fetch_add(1)) < count;) {
        body(i, thread);
        if (done.fetch_add(1) + 1 == count) {
          std::lock_guard<std::mutex> lock(mutex);
          finished.notify_all();
        }
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex);
      if (!failure) failure = std::current_exception();
      failed.store(true);
      next.store(count);
      finished.notify_all();
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(work, t);
  if (progress) {
    std::unique_lock<std::mutex> lock(mutex);
    while (done.load() < count && !failed.load()) {
      lock.unlock();
      progress(done.load(), count);
      lock.lock();
      finished.wait_for(lock, std::chrono::milliseconds(100), [&] { return done.load() >= count || failed.load(); });
    }
  }
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  if (progress) progress(count, count);
}

}  // namespace envgrid

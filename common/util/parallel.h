// The one thread pool loop of the project: items [0, count) handed out one at a time to `threads` threads.
// body(item, thread) runs on thread index `thread` in [0, threads), so callers keep per-thread state in a
// vector and merge it after. The first exception stops the hand-out and is rethrown here. progress(done,
// count), when given, is called from the calling thread about 10 times a second and once at the end.
#pragma once
#include <cstddef>
#include <functional>

namespace envgrid {

int resolve_threads(int threads);  // 0 or less = all cores
void parallel_for(size_t count, int threads, const std::function<void(size_t item, int thread)>& body,
                  const std::function<void(size_t, size_t)>& progress = {});

}  // namespace envgrid

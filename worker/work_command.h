// `envgrid-worker work`: the farm worker daemon. Registers with the server, leases tasks, keeps every
// asset and blob in a size-limited local content-addressed cache, runs learning and tile tasks with all
// its threads, heartbeats while it works, uploads results with retries. SIGTERM: finish the current
// task (upload included), then exit.
#pragma once
#include <CLI/CLI.hpp>
#include <string>

namespace envgrid {

struct WorkOptions {
  std::string server = "http://127.0.0.1:8420", token_file, cache_dir = "envgrid-worker-cache", name;
  std::string ca_file;  // trusted CA certificates (PEM) for an https:// server; empty = the system's
  int threads = 0;
  uint64_t cache_max_bytes = uint64_t(20) << 30;
  double poll_seconds = 0.5;
};

void add_work_options(CLI::App& cmd, WorkOptions& o);
int run_work(const WorkOptions& o);

}  // namespace envgrid

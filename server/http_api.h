// The HTTP API of proto/openapi.yaml on cpp-httplib: assets, jobs, the worker protocol, health and
// metrics. Requests are authenticated by bearer tokens of two scopes (admin, worker) and validated.
#pragma once
#include <atomic>
#include <memory>
#include <string>

#include "server/asset_store.h"
#include "server/job_store.h"
#include "server/state_dir_lock.h"

namespace envgrid {

struct ServerConfig {
  std::string listen_host = "127.0.0.1";
  int port = 8420;
  std::string state_dir = "envgrid-state";
  std::string admin_token, worker_token;  // empty: read or create DIR/admin.token, DIR/worker.token
  uint64_t max_asset_bytes = uint64_t(1) << 30;
  size_t max_json_bytes = size_t(4) << 20;
  size_t max_data_uri_bytes = size_t(64) << 20;
  LeasePolicy lease;
  int http_threads = 256;         // connection threads (cpp-httplib: one per connection being served)
  int read_timeout_seconds = 10;  // a client silent this long mid-request is dropped
  int keep_alive_seconds = 0;     // 0: one request per connection
  // Below this much free space in the state folder uploads are refused (507) and /readyz says not ready,
  // so that the database (which needs room to commit) and results in flight are not the ones that fail.
  uint64_t min_free_bytes = uint64_t(256) << 20;
  // Jobs that ended this many days ago are deleted with the assets no remaining job references and no
  // one has wanted since (0: keep everything).
  double retention_days = 0;
};

class Server {
 public:
  explicit Server(ServerConfig config);
  ~Server();
  // Binds and serves until stop(); returns false when the address cannot be bound.
  bool listen();
  // Binds only, so the caller can start local workers before serving.
  int bind();
  void serve_bound();
  void stop();
  const ServerConfig& config() const { return config_; }

 private:
  struct Impl;
  StateDirLock state_lock_;  // first: held before the database opens, released after it closes
  std::unique_ptr<Impl> impl_;
  ServerConfig config_;
};

// Reads DIR/NAME, or creates it (mode 0600) with a fresh random token.
std::string load_or_create_token(const std::string& dir, const std::string& name);

}  // namespace envgrid

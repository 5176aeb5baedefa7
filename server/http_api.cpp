#include "server/http_api.h"

#include <httplib.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "common/lightgrid/learn_part_blob.h"
#include "common/util/log.h"
#include "server/api/handlers.h"
#include "server/api/route_table.h"

namespace envgrid {

namespace fs = std::filesystem;

std::string load_or_create_token(const std::string& dir, const std::string& name) {
  fs::path p = fs::path(dir) / name;
  if (fs::exists(p)) {
    std::ifstream f(p);
    std::string t;
    std::getline(f, t);
    if (t.size() < 16) throw std::runtime_error(p.string() + ": token shorter than 16 characters");
    return t;
  }
  std::string t = random_hex(24);
  {
    std::ofstream f(p);
    f << t << "\n";
    if (!f) throw std::runtime_error(p.string() + ": cannot write token");
  }
  ::chmod(p.c_str(), 0600);
  return t;
}

namespace {

// Every operation of proto/openapi.yaml: method, path, who may call it, handler (server/api/handlers.h).
void add_routes(api::RouteTable& r) {
  using api::Scope;
  namespace h = api;
  r.get("/healthz", Scope::anyone, h::healthz);
  r.get("/readyz", Scope::anyone, h::readyz);
  r.get("/metrics", Scope::anyone, h::metrics);
  r.get("/v1/queue", Scope::anyone, h::queue);
  r.get("/v1/auth/check", Scope::admin_or_worker, h::auth_check);
  r.get("/v1/openapi.yaml", Scope::anyone, h::openapi);
  r.get("/", Scope::anyone, h::dashboard);
  r.get(R"(/dashboard/([^/]+))", Scope::anyone, h::dashboard_file);
  r.get("/v1/events", Scope::admin, h::events);
  r.get(R"(/v1/assets/([^/]+))", Scope::admin_or_worker, h::get_asset);
  r.put(R"(/v1/assets/([^/]+))", Scope::admin_or_worker, h::put_asset);
  r.post("/v1/jobs", Scope::admin, h::create_job);
  r.get("/v1/jobs", Scope::admin, h::list_jobs);
  r.get(R"(/v1/jobs/([^/]+))", Scope::admin, h::get_job);
  r.del(R"(/v1/jobs/([^/]+))", Scope::admin, h::delete_job);
  r.post(R"(/v1/jobs/([^/]+)/cancel)", Scope::admin, h::cancel_job);
  r.post(R"(/v1/jobs/([^/]+)/pause)", Scope::admin, h::pause_job);
  r.post(R"(/v1/jobs/([^/]+)/resume)", Scope::admin, h::resume_job);
  r.post(R"(/v1/jobs/([^/]+)/requeue-failed)", Scope::admin, h::requeue_failed);
  r.get(R"(/v1/jobs/([^/]+)/tasks)", Scope::admin, h::job_tasks);
  r.get(R"(/v1/jobs/([^/]+)/image\.exr)", Scope::admin, h::get_job_image);
  r.get(R"(/v1/jobs/([^/]+)/frames/(\d{1,8})/image\.exr)", Scope::admin, h::get_job_frame_image);
  r.get(R"(/v1/jobs/([^/]+)/preview\.png)", Scope::admin, h::get_job_preview);
  r.get("/v1/workers", Scope::admin, h::list_workers);
  r.del(R"(/v1/workers/((?!register$)[^/]+))", Scope::admin, h::remove_worker);  // any id but "register"
  r.post(R"(/v1/workers/([^/]+)/drain)", Scope::admin, h::drain_worker);
  r.post("/v1/workers/register", Scope::worker, h::register_worker);
  r.post(R"(/v1/workers/([^/]+)/lease)", Scope::worker, h::lease_task);
  r.post(R"(/v1/tasks/([^/]+)/heartbeat)", Scope::worker, h::heartbeat_task);
  r.post(R"(/v1/tasks/([^/]+)/complete)", Scope::worker, h::complete_task);
  r.post(R"(/v1/tasks/([^/]+)/fail)", Scope::worker, h::fail_task);
  r.install_error_answers();
}

}  // namespace

struct Server::Impl {
  explicit Impl(const ServerConfig& config) : api(config), routes(http, api) {}
  api::ApiContext api;
  httplib::Server http;
  api::RouteTable routes;
  std::thread reaper;
  double next_retention_sweep = 0;

  void configure_http(const ServerConfig& config);
  void retention_sweep();
  void reap_until_stopped();
};

// Retention: the jobs that ended more than retention_days ago, then every asset that no remaining job
// references and that nobody uploaded, fetched or asked for within the same period.
void Server::Impl::retention_sweep() {
  const ServerConfig& cfg = api.cfg;
  if (cfg.retention_days <= 0) return;
  const double now = now_seconds(), period = cfg.retention_days * 86400.0;
  if (now < next_retention_sweep) return;
  next_retention_sweep = now + std::clamp(period / 10, 1.0, 3600.0);
  const double before = now - period;
  const auto kept = api.jobs.delete_jobs_ended_before(before);
  uint64_t files = 0, bytes = 0;
  api.assets.for_each([&](const std::string& digest, double mtime, uint64_t size) {
    if (kept.referenced.count(digest) || mtime >= before) return;
    if (api.assets.remove(digest)) {
      ++files;
      bytes += size;
    }
  });
  if (kept.deleted_jobs.empty() && files == 0) return;
  api.jobs.add_counter("retention_jobs_deleted", int64_t(kept.deleted_jobs.size()));
  api.jobs.add_counter("retention_assets_deleted", int64_t(files));
  log_info("retention: deleted jobs and the assets only they used",
           {{"jobs", std::to_string(kept.deleted_jobs.size())},
            {"assets", std::to_string(files)},
            {"bytes", std::to_string(bytes)},
            {"retention_days", std::to_string(cfg.retention_days)}});
}

// Every 2 s: expired leases back to the queue, and the retention sweep when it is due.
void Server::Impl::reap_until_stopped() {
  while (!api.stopping) {
    for (int i = 0; i < 20 && !api.stopping; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    try {
      api.jobs.expire_leases();
    } catch (const std::exception& e) {
      log_error("lease reaper", {{"error", e.what()}});
    }
    try {
      retention_sweep();
    } catch (const std::exception& e) {
      log_error("retention sweep", {{"error", e.what()}});
    }
  }
}

void Server::Impl::configure_http(const ServerConfig& config) {
  http.new_task_queue = [n = config.http_threads] { return new httplib::ThreadPool(size_t(n)); };
  http.set_payload_max_length(size_t(config.max_asset_bytes));
  // One structured line per request (an access log): method, path, status, body size, client address.
  http.set_logger([](const httplib::Request& req, const httplib::Response& res) {
    log_info("request", {{"method", req.method},
                         {"path", req.path},
                         {"status", std::to_string(res.status)},
                         {"body_bytes", std::to_string(res.body.size())},  // streamed assets: 0 (see bytes_served)
                         {"remote", req.remote_addr}});
  });
  // Every connection holds one of http_threads threads while the server reads its request, so a client
  // that stalls holds one until the read timeout (per read: a slow upload that keeps sending is not cut),
  // and an idle keep-alive connection holds one until the keep-alive timeout. 16 stalled connections took
  // all 16 threads of the first release and /healthz stopped answering
  // (Farm.stalled_connections_do_not_starve_the_server); behind a reverse proxy (docs/farm.md) clients
  // never reach these threads directly.
  http.set_read_timeout(config.read_timeout_seconds, 0);
  http.set_write_timeout(60, 0);
  // Keep-alive off by default: an open idle connection would hold a thread between a worker's requests,
  // so the threads would bound the clients connected rather than the requests in flight.
  if (config.keep_alive_seconds > 0) {
    http.set_keep_alive_timeout(config.keep_alive_seconds);
  } else {
    http.set_keep_alive_max_count(1);
  }
}

namespace {
ServerConfig with_tokens(ServerConfig config) {
  fs::create_directories(config.state_dir);
  if (config.admin_token.empty()) config.admin_token = load_or_create_token(config.state_dir, "admin.token");
  if (config.worker_token.empty()) config.worker_token = load_or_create_token(config.state_dir, "worker.token");
  return config;
}
}  // namespace

Server::Server(ServerConfig config) : state_lock_(config.state_dir), config_(with_tokens(std::move(config))) {
  impl_ = std::make_unique<Impl>(config_);
  // Learning's stopping rule after each round, on the parts' integer sums: the merge applies the same
  // rule, so the farm learns only the rounds the one-pass learner would (and gets its bytes).
  impl_->api.jobs.set_learning_stop_rule(
      [impl = impl_.get()](const nlohmann::json& request, const std::vector<std::string>& digests) {
        const LearnSettings settings = job_request_from_json(request).frame.learn_settings();
        std::vector<std::vector<uint8_t>> parts;
        for (const auto& d : digests) parts.push_back(impl->api.assets.read(d, impl->api.cfg.max_asset_bytes));
        return learning_stops_after(parts, settings);
      });
  impl_->configure_http(config_);
  add_routes(impl_->routes);
  // A crash between a frame's last tile and its assembly leaves it `assembling`: finish it now.
  for (const auto& [id, frame] : impl_->api.jobs.frames_to_assemble()) impl_->api.assembler.assemble(id, frame);
  impl_->reaper = std::thread([this] { impl_->reap_until_stopped(); });
}

Server::~Server() {
  stop();
  if (impl_->reaper.joinable()) impl_->reaper.join();
}

int Server::bind() {
  if (config_.port == 0) return impl_->http.bind_to_any_port(config_.listen_host.c_str());
  return impl_->http.bind_to_port(config_.listen_host.c_str(), config_.port) ? config_.port : -1;
}

void Server::serve_bound() { impl_->http.listen_after_bind(); }

bool Server::listen() {
  if (bind() < 0) return false;
  serve_bound();
  return true;
}

void Server::stop() {
  impl_->api.stopping = true;
  impl_->http.stop();
}

}  // namespace envgrid

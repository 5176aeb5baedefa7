// envgrid-server: `serve` runs the job server (optionally with local workers); `submit` sends a job;
// `healthcheck` probes a server's /readyz; `jobs`, `job`, `workers`, `worker` list and act on them.
#include <malloc.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>
#include <vector>

#include "common/util/log.h"
#include "server/admin_command.h"
#include "server/healthcheck.h"
#include "server/http_api.h"
#include "server/submit.h"

namespace {
// Set by SIGINT / SIGTERM (all a handler may safely do); stop_when_signalled acts on it.
std::atomic<bool> g_stop_requested{false};
void on_signal(int) { g_stop_requested.store(true); }

// Whether the process has exited (reaped here), without waiting.
bool has_exited(pid_t pid) { return waitpid(pid, nullptr, WNOHANG) == pid; }

// A stop that ends (issue 25): once signalled, the local workers are sent SIGTERM first and given
// drain_seconds to finish and upload the tasks they hold, while the server still listens for them; a
// worker still running then is killed (its lease expires and another worker renders the task again).
// Only then does the server stop. Before, the server stopped listening first and waited for workers
// that could no longer reach it.
void stop_when_signalled(envgrid::Server& server, std::vector<pid_t>& workers, double drain_seconds) {
  while (!g_stop_requested.load()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  envgrid::log_info("stopping", {{"local_workers", std::to_string(workers.size())},
                                 {"drain_seconds", std::to_string(drain_seconds)}});
  for (pid_t p : workers) kill(p, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(drain_seconds);
  std::vector<pid_t> running = workers;
  while (!running.empty() && std::chrono::steady_clock::now() < deadline) {
    std::erase_if(running, has_exited);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  for (pid_t p : running) {
    envgrid::log_warn("local worker did not finish in time, killed", {{"pid", std::to_string(p)}});
    kill(p, SIGKILL);
    waitpid(p, nullptr, 0);
  }
  workers.clear();
  server.stop();
}

// Starts `count` envgrid-worker processes (from the folder of this binary) against the server.
std::vector<pid_t> start_local_workers(int count, const std::string& url, const std::string& state_dir, int threads) {
  std::string self = std::filesystem::read_symlink("/proc/self/exe").parent_path() / "envgrid-worker";
  std::vector<pid_t> pids;
  for (int i = 0; i < count; ++i) {
    std::string cache = (std::filesystem::path(state_dir) / ("worker-cache-" + std::to_string(i))).string();
    std::string token = (std::filesystem::path(state_dir) / "worker.token").string();
    std::string name = "local-" + std::to_string(i), th = std::to_string(threads);
    pid_t pid = fork();
    if (pid == 0) {
      // A local worker ends with its server, however the server ends (a SIGKILL included): without this
      // it retried against a dead address for hours (issue 25). SIGTERM lets it finish its task first.
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() == 1) _exit(0);  // the server died before the line above took effect
      execl(self.c_str(), self.c_str(), "work", "--server", url.c_str(), "--token-file", token.c_str(), "--cache-dir",
            cache.c_str(), "--name", name.c_str(), "--threads", th.c_str(), (char*)nullptr);
      std::perror("exec envgrid-worker");
      _exit(127);
    }
    if (pid > 0) pids.push_back(pid);
  }
  return pids;
}
}  // namespace

namespace {

struct ServeOptions {
  envgrid::ServerConfig cfg;
  std::string listen = "127.0.0.1:8420";
  int local_workers = 0, worker_threads = 0;
  double drain_seconds = 60;
};

void add_serve_options(CLI::App& serve, ServeOptions& o) {
  envgrid::ServerConfig& cfg = o.cfg;
  serve.add_option("--listen", o.listen, "HOST:PORT to listen on (port 0 = any free port)")->capture_default_str();
  serve.add_option("--state-dir", cfg.state_dir, "Database, assets and tokens")->capture_default_str();
  serve.add_option("--local-workers", o.local_workers, "Start N worker processes on this machine")
      ->capture_default_str();
  serve
      .add_option("--drain-seconds", o.drain_seconds,
                  "On SIGTERM/SIGINT, how long local workers get to finish their tasks before the server stops")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 86400.0));
  serve.add_option("--worker-threads", o.worker_threads, "Threads per local worker (0 = cores / N)")
      ->capture_default_str();
  serve.add_option("--lease-seconds", cfg.lease.lease_seconds, "Task lease duration")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 86400.0));
  serve
      .add_option("--learn-parts", cfg.lease.learn_parts,
                  "Split each frame's learning into this many tasks, learned by any workers at once (the grid is the "
                  "same for any split)")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  serve.add_option("--admin-token", cfg.admin_token, "Admin token (default: DIR/admin.token, created on first start)");
  serve.add_option("--worker-token", cfg.worker_token, "Worker token (default: DIR/worker.token)");
  serve.add_option("--max-asset-bytes", cfg.max_asset_bytes, "Largest accepted upload")->capture_default_str();
  serve
      .add_option("--http-threads", cfg.http_threads,
                  "Connection threads: at least the clients served at once (workers, submitters, probes)")
      ->capture_default_str()
      ->check(CLI::Range(4, 4096));
  serve
      .add_option("--read-timeout", cfg.read_timeout_seconds,
                  "Seconds a client may stay silent in the middle of a request before it is dropped")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600));
  serve
      .add_option("--min-free-bytes", cfg.min_free_bytes,
                  "Free space the state folder keeps: below it uploads get 507 and /readyz is not ready")
      ->capture_default_str();
  serve
      .add_option("--retention-days", cfg.retention_days,
                  "Delete jobs that ended this many days ago, and the assets only they used (0 = keep all)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 36500.0));
  serve
      .add_option("--keep-alive", cfg.keep_alive_seconds,
                  "Seconds an idle connection is kept open (0: one request per connection, so idle clients hold "
                  "no thread)")
      ->capture_default_str()
      ->check(CLI::Range(0, 3600));
}

// --listen HOST:PORT into the config; false (said on stderr) when it is not one.
bool parse_listen(const std::string& listen, envgrid::ServerConfig& cfg) {
  auto colon = listen.rfind(':');
  if (colon == std::string::npos) {
    std::fprintf(stderr, "error: --listen: expected HOST:PORT, got '%s'\n", listen.c_str());
    return false;
  }
  cfg.listen_host = listen.substr(0, colon);
  const std::string port_text = listen.substr(colon + 1);
  char* end = nullptr;
  long port = std::strtol(port_text.c_str(), &end, 10);
  if (port_text.empty() || *end != '\0' || port < 0 || port > 65535) {
    std::fprintf(stderr, "error: --listen: port must be a number in [0, 65535], got '%s'\n", port_text.c_str());
    return false;
  }
  cfg.port = int(port);
  return true;
}

int run_serve(const ServeOptions& o) {
  const envgrid::ServerConfig& cfg = o.cfg;
  // glibc gives every thread that allocates its own arena (up to 8 per core), and memory freed in one
  // is not returned while any of its pages is in use: with 32+ HTTP threads each handling a job's blobs
  // and images, the server's RSS grew with the jobs in flight (24 concurrent small jobs: 951 MB peak,
  // 879 MB after; with 2 arenas 321 MB and 258 MB; issue 25, docs/farm.md). The allocations are large
  // and brief, so two arenas cost no measurable contention.
  mallopt(M_ARENA_MAX, 2);
  try {
    envgrid::Server server(cfg);
    int port = server.bind();
    if (port < 0) {
      std::fprintf(stderr, "error: cannot listen on %s\n", o.listen.c_str());
      return 2;
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    std::string url = "http://" + cfg.listen_host + ":" + std::to_string(port);
    envgrid::log_info("serving", {{"url", url}, {"state_dir", cfg.state_dir}});
    std::printf("listening on %s\n", url.c_str());
    std::fflush(stdout);
    std::vector<pid_t> workers;
    if (o.local_workers > 0) {
      int threads = o.worker_threads > 0 ? o.worker_threads
                                         : std::max(1, int(std::thread::hardware_concurrency()) / o.local_workers);
      workers = start_local_workers(o.local_workers, url, cfg.state_dir, threads);
    }
    std::thread stopper([&] { stop_when_signalled(server, workers, o.drain_seconds); });
    server.serve_bound();
    // serve_bound returns once the stopper stopped the server (or when serving failed: then stop the
    // stopper the same way, which also ends the local workers).
    g_stop_requested.store(true);
    stopper.join();
    envgrid::log_info("stopped");
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"envgrid render-farm job server"};
  app.require_subcommand(1);
  ServeOptions serve;
  add_serve_options(*app.add_subcommand("serve", "Run the job server"), serve);
  envgrid::HealthcheckOptions healthcheck;
  auto* healthcheck_cmd = app.add_subcommand("healthcheck", "Exit 0 when the server is ready (a container probe)");
  envgrid::add_healthcheck_options(*healthcheck_cmd, healthcheck);
  envgrid::SubmitOptions submit;
  auto* submit_cmd = app.add_subcommand("submit", "Upload a scene and map, submit a job, wait and download the EXR");
  envgrid::add_submit_options(*submit_cmd, submit);
  envgrid::AdminOptions admin;
  const envgrid::AdminCommands admin_cmds = envgrid::add_admin_commands(app, admin);
  CLI11_PARSE(app, argc, argv);
  if (admin_cmds.given()) return envgrid::run_admin(admin_cmds, admin);
  if (*healthcheck_cmd) return envgrid::run_healthcheck(healthcheck);
  if (*submit_cmd) return envgrid::run_submit(submit);
  if (!parse_listen(serve.listen, serve.cfg)) return 2;
  return run_serve(serve);
}

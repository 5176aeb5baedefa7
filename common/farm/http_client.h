// A small blocking HTTP client on libcurl for workers and the submit command: bearer auth, bodies in
// memory, retries with backoff on connection failures (a server restart is ridden out).
#pragma once
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "common/util/log.h"

namespace envgrid {

struct HttpResponse {
  long status = 0;  // 0 = no response (connection failed)
  std::string body;
  std::string error;  // curl's message when status == 0
  // No response for a reason retrying cannot mend: the server's TLS certificate is not trusted (or the
  // CA file cannot be read), an unsupported URL scheme. with_retries returns it at once.
  bool permanent = false;
};

class HttpClient {
 public:
  // ca_file: PEM certificates to trust for an https:// server (a farm's own CA behind a reverse proxy);
  // empty = the system's store.
  HttpClient(std::string base_url, std::string token, std::string ca_file = "");
  HttpResponse get(const std::string& path) const;
  HttpResponse head(const std::string& path) const;
  HttpResponse post_json(const std::string& path, const std::string& json) const;
  HttpResponse put_bytes(const std::string& path, const void* data, size_t size) const;
  HttpResponse del(const std::string& path) const;
  // Retries while there is no response or a 5xx, with exponential backoff up to max_wait_s between tries,
  // until `give_up_after_s` (0 = forever) or *stop is set. A client for which retrying a 507 (the
  // server's storage is full) cannot help sets retry_insufficient_storage false and gets it at once.
  template <class F>
  HttpResponse with_retries(F&& call, double give_up_after_s = 0, const std::atomic<bool>* stop = nullptr,
                            bool retry_insufficient_storage = true) const;
  const std::string& base_url() const { return base_; }
  // Bounds each request, connecting included, to `seconds` instead of the defaults (5 s to connect,
  // 600 s in all), for a probe that must answer within its own deadline.
  void set_timeout(double seconds) { timeout_ms_ = std::max(1L, long(seconds * 1000)); }

 private:
  long timeout_ms_ = 0;  // 0 = the defaults
  HttpResponse request(const std::string& method, const std::string& path, const void* body, size_t size,
                       const char* content_type) const;
  std::string base_, token_, ca_file_;
};

// The first line of a token file (admin or worker token); throws naming the file when it is unreadable or
// empty.
std::string read_token_file(const std::string& path);
// What the server said: its {"error": ...} text, or the body as it came.
std::string server_message(const HttpResponse& r);

void sleep_seconds(double s);
double monotonic_seconds();

template <class F>
HttpResponse HttpClient::with_retries(F&& call, double give_up_after_s, const std::atomic<bool>* stop,
                                      bool retry_insufficient_storage) const {
  double start = monotonic_seconds(), wait = 0.2, last_log = -1e9;
  for (;;) {
    HttpResponse r = call();
    if (r.status != 0 && r.status < 500) return r;
    if (r.permanent) return r;
    if (r.status == 507 && !retry_insufficient_storage) return r;
    if ((give_up_after_s > 0 && monotonic_seconds() - start > give_up_after_s) || (stop && stop->load())) return r;
    // Say why we wait, in the server's words when it answered: on the first failure, then every 30 s.
    if (monotonic_seconds() - last_log >= 30) {
      last_log = monotonic_seconds();
      log_warn(r.status == 0 ? "server not answering, retrying" : "server error, retrying",
               {{"server", base_},
                {"status", std::to_string(r.status)},
                {"error", r.status == 0 ? r.error : r.body.substr(0, 300)},
                {"waited_s", std::to_string(int(last_log - start))}});
    }
    sleep_seconds(wait);
    wait = std::min(wait * 2, 5.0);
  }
}

}  // namespace envgrid

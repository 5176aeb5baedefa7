// The dashboard tag: the built-in web dashboard's files (server/dashboard/, no data, no token: every
// request the page makes sends the admin token it asked for), the contract, and the live feed.
#include <thread>

#include "server/api/handlers.h"
#include "server/dashboard_files.h"

namespace envgrid::api {

namespace {
void serve_dashboard_file(const std::string& name, Response& res) {
  const DashboardFile* f = find_dashboard_file(name);
  if (!f) return reply_error(res, 404, "the dashboard has no file " + name);
  res.set_header("Cache-Control", "no-cache");
  res.set_header("Content-Security-Policy", "default-src 'self'; img-src 'self' blob:; style-src 'self'");
  res.set_content(reinterpret_cast<const char*>(f->data), f->size, f->content_type);
}
}  // namespace

void dashboard(ApiContext&, const Request&, Response& res) { serve_dashboard_file("index.html", res); }
void dashboard_file(ApiContext&, const Request& req, Response& res) { serve_dashboard_file(req.matches[1], res); }
// The contract itself, for tools that read it from the server they talk to (public).
void openapi(ApiContext&, const Request&, Response& res) { serve_dashboard_file("openapi.yaml", res); }

// Live state as Server-Sent Events: the whole state, then every second what changed
// (server/event_feed.h). Each stream holds one connection thread, so it ends after max_seconds (the
// page reconnects); behind nginx, X-Accel-Buffering passes events through unbuffered.
void events(ApiContext& api, const Request& req, Response& res) {
  double max_seconds = 600;
  if (req.has_param("max_seconds")) {
    const std::string v = req.get_param_value("max_seconds");
    char* end = nullptr;
    max_seconds = std::strtod(v.c_str(), &end);
    if (v.empty() || *end != '\0' || !(max_seconds >= 1 && max_seconds <= 3600))
      return reply_error(res, 400, "max_seconds: '" + v + "' is not a number of seconds in [1, 3600]");
  }
  res.set_header("Cache-Control", "no-store");
  res.set_header("X-Accel-Buffering", "no");
  const double until = now_seconds() + max_seconds;
  auto seen = std::make_shared<uint64_t>(0);
  res.set_chunked_content_provider("text/event-stream", [&api, until, seen](size_t, httplib::DataSink& sink) {
    if (api.stopping || now_seconds() > until) {
      sink.done();
      return true;
    }
    // The whole state first, then what changed; a comment when nothing did (a dead client shows up
    // as a failed write).
    std::string event = api.events.next_event(seen.get());
    if (event.empty()) event = ": no change\n\n";
    if (!sink.write(event.data(), event.size())) return false;
    for (int i = 0; i < 10 && !api.stopping; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    return true;
  });
}

}  // namespace envgrid::api

#include "server/healthcheck.h"

#include <cstdio>

#include "common/farm/http_client.h"

namespace envgrid {

void add_healthcheck_options(CLI::App& cmd, HealthcheckOptions& o) {
  cmd.add_option("--url", o.url, "URL to GET (the server's /readyz)")->capture_default_str();
  cmd.add_option("--timeout", o.timeout_seconds, "Seconds to wait for the answer, connecting included")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 3600.0));
}

int run_healthcheck(const HealthcheckOptions& o) {
  // The whole URL as the base and an empty path: the client only appends, and /readyz needs no token.
  HttpClient http(o.url, "");
  http.set_timeout(o.timeout_seconds);
  const HttpResponse r = http.get("");
  if (r.status == 200) return 0;
  if (r.status == 0) {
    std::fprintf(stderr, "healthcheck: %s: no answer: %s\n", o.url.c_str(), r.error.c_str());
    return 1;
  }
  // One line even for a multi-line or long body: the engine keeps only the probe's last output.
  std::string body = r.body.substr(0, 300);
  for (char& ch : body)
    if (ch == '\n' || ch == '\r') ch = ' ';
  while (!body.empty() && body.back() == ' ') body.pop_back();
  std::fprintf(stderr, "healthcheck: %s answered %ld: %s\n", o.url.c_str(), r.status,
               body.empty() ? "(empty body)" : body.c_str());
  return 1;
}

}  // namespace envgrid

// `envgrid-server healthcheck`: the probe a container engine runs (the image has no curl): GETs the
// readiness URL, exits 0 on 200, otherwise prints one line saying what came back and exits 1.
#pragma once
#include <CLI/CLI.hpp>
#include <string>

namespace envgrid {

struct HealthcheckOptions {
  std::string url = "http://127.0.0.1:8420/readyz";
  double timeout_seconds = 5;
};

void add_healthcheck_options(CLI::App& cmd, HealthcheckOptions& o);
int run_healthcheck(const HealthcheckOptions& o);

}  // namespace envgrid

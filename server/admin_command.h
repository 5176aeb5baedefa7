// `envgrid-server jobs | job ACTION | workers | worker ACTION`: the dashboard's lists and actions from a
// shell, through the same HTTP API (proto/openapi.yaml). An action takes job or worker ids, or every job
// in a state (`--state failed`), applies to each, says what each answered and ends with "N of M
// applied"; it exits 0 only when all were.
#pragma once
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace envgrid {

struct AdminOptions {
  std::string server = "http://127.0.0.1:8420", token_file, ca_file;
  std::string action;            // job: pause resume cancel requeue-failed delete; worker: drain remove
  std::vector<std::string> ids;  // job or worker ids
  std::string state;             // jobs in this state (list filter, or what an action applies to)
  bool json = false;             // lists: the API's JSON instead of a table
  bool yes = false;              // delete / remove without naming ids: --state needs --yes
};

// Adds the four subcommands to `app`; run_admin runs whichever was given (nonzero exit on any failure).
struct AdminCommands {
  CLI::App *jobs = nullptr, *job = nullptr, *workers = nullptr, *worker = nullptr;
  bool given() const { return *jobs || *job || *workers || *worker; }
};
AdminCommands add_admin_commands(CLI::App& app, AdminOptions& o);
int run_admin(const AdminCommands& commands, const AdminOptions& o);

}  // namespace envgrid

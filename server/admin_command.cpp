#include "server/admin_command.h"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "common/farm/http_client.h"

namespace envgrid {
using nlohmann::json;

namespace {

// An admin command waits this long for a server that does not answer (a restart), then says so.
constexpr double kAdminRetrySeconds = 30;

const std::vector<std::string> kJobActions = {"pause", "resume", "cancel", "requeue-failed", "delete"};
const std::vector<std::string> kWorkerActions = {"drain", "remove"};
// Job states, and 'paused' (a job's flag), as filters.
const std::vector<std::string> kJobFilters = {"queued",    "learning", "rendering", "assembling",
                                              "completed", "failed",   "canceled",  "paused"};

void add_connection_options(CLI::App& cmd, AdminOptions& o) {
  cmd.add_option("--server", o.server, "Server URL")->capture_default_str();
  cmd.add_option("--token-file", o.token_file, "File holding the admin token (DIR/admin.token)")->required();
  cmd.add_option("--ca-file", o.ca_file, "PEM certificates to trust for an https:// server (default: the system's)")
      ->check(CLI::ExistingFile);
}

json get_json(const HttpClient& http, const std::string& path) {
  const HttpResponse r = http.with_retries([&] { return http.get(path); }, kAdminRetrySeconds, nullptr, false);
  if (r.status != 200)
    throw std::runtime_error(
        "GET " + path + ": " +
        (r.status == 0 ? "no answer: " + r.error : std::to_string(r.status) + " " + server_message(r)));
  json j = json::parse(r.body, nullptr, false);
  if (j.is_discarded()) throw std::runtime_error("GET " + path + ": the answer is not JSON");
  return j;
}

std::vector<json> jobs_in_state(const json& list, const std::string& state) {
  std::vector<json> out;
  for (const auto& j : list["jobs"])
    if (state.empty() || j.value("state", "") == state || (state == "paused" && j.value("paused", false)))
      out.push_back(j);
  return out;
}

int list_jobs(const HttpClient& http, const AdminOptions& o) {
  const json list = get_json(http, "/v1/jobs");
  const auto jobs = jobs_in_state(list, o.state);
  if (o.json) {
    std::printf("%s\n", json(jobs).dump(2).c_str());
    return 0;
  }
  std::printf("%-22s %-20s %13s %7s %9s  %s\n", "JOB", "STATE", "TILES", "FAILED", "LEARNING", "SUBMITTED");
  for (const auto& j : jobs) {
    const std::string state = j.value("state", "") + (j.value("paused", false) ? " (paused)" : "");
    const std::string tiles =
        std::to_string(j.value("tiles_done", 0)) + "/" + std::to_string(j.value("tiles_total", 0));
    std::string learning = "-";
    if (j.contains("learn_progress") && j["learn_progress"].is_number())
      learning = std::to_string(int(100 * j["learn_progress"].get<double>() + 0.5)) + " %";
    std::printf("%-22s %-20s %13s %7d %9s  %s\n", j.value("id", "").c_str(), state.c_str(), tiles.c_str(),
                j.value("tiles_failed", 0), learning.c_str(), j.value("created_at", "").c_str());
  }
  std::printf("%zu job%s\n", jobs.size(), jobs.size() == 1 ? "" : "s");
  return 0;
}

int list_workers(const HttpClient& http, const AdminOptions& o) {
  const json list = get_json(http, "/v1/workers");
  if (o.json) {
    std::printf("%s\n", list["workers"].dump(2).c_str());
    return 0;
  }
  std::printf("%-20s %-16s %-10s %7s %9s %6s %6s  %s\n", "WORKER", "NAME", "STATE", "THREADS", "SEEN", "DONE", "FAILED",
              "TASK");
  for (const auto& w : list["workers"]) {
    const std::string seen = std::to_string(int(w.value("seconds_since_seen", 0.0))) + " s ago";
    const std::string task = w.contains("current_task") && w["current_task"].is_string() ? w["current_task"] : "-";
    std::printf("%-20s %-16s %-10s %7d %9s %6d %6d  %s\n", w.value("id", "").c_str(), w.value("name", "").c_str(),
                w.value("draining", false) ? "draining" : "working", w.value("threads", 0), seen.c_str(),
                w.value("tasks_done", 0), w.value("tasks_failed", 0), task.c_str());
  }
  std::printf("%zu worker%s\n", list["workers"].size(), list["workers"].size() == 1 ? "" : "s");
  return 0;
}

// One action on one job or worker: the request the dashboard makes, and what to say of the answer.
HttpResponse act(const HttpClient& http, const std::string& kind, const std::string& action, const std::string& id) {
  const std::string path = (kind == "job" ? "/v1/jobs/" : "/v1/workers/") + id;
  return http.with_retries(
      [&] {
        return action == "delete" || action == "remove" ? http.del(path) : http.post_json(path + "/" + action, "{}");
      },
      kAdminRetrySeconds, nullptr, false);
}

std::string applied_text(const std::string& action, const json& body) {
  const json answer = body.is_object() ? body : json::object();
  if (action == "requeue-failed") return std::to_string(answer.value("tasks_requeued", 0)) + " task(s) requeued";
  if (action == "remove") return "removed, " + std::to_string(answer.value("tasks_requeued", 0)) + " task(s) requeued";
  if (action == "drain") return "draining: it finishes its task, then exits";
  if (action == "delete") return "deleted";
  return action == "cancel" ? "canceled" : action + "d";
}

int apply_action(const HttpClient& http, const std::string& kind, const AdminOptions& o) {
  std::vector<std::string> ids = o.ids;
  if (!o.state.empty()) {
    if ((o.action == "delete") && !o.yes)
      throw std::runtime_error("job delete --state " + o.state + " deletes every such job: add --yes to confirm");
    for (const auto& j : jobs_in_state(get_json(http, "/v1/jobs"), o.state)) ids.push_back(j.value("id", ""));
  }
  if (ids.empty()) {
    std::printf("%s %s: no %s%s\n", kind.c_str(), o.action.c_str(), kind.c_str(),
                o.state.empty() ? " named" : (" in state " + o.state).c_str());
    return o.state.empty() ? 2 : 0;
  }
  size_t applied = 0;
  for (const auto& id : ids) {
    const HttpResponse r = act(http, kind, o.action, id);
    if (r.status == 200) {
      ++applied;
      std::printf("%s: %s\n", id.c_str(), applied_text(o.action, json::parse(r.body, nullptr, false)).c_str());
    } else {
      std::printf("%s: not applied (%s): %s\n", id.c_str(),
                  r.status == 0 ? "no answer" : std::to_string(r.status).c_str(),
                  r.status == 0 ? r.error.c_str() : server_message(r).c_str());
    }
  }
  std::printf("%s %s: %zu of %zu applied\n", kind.c_str(), o.action.c_str(), applied, ids.size());
  return applied == ids.size() ? 0 : 1;
}

}  // namespace

AdminCommands add_admin_commands(CLI::App& app, AdminOptions& o) {
  AdminCommands c;
  c.jobs = app.add_subcommand("jobs", "List the server's jobs (a table, or --json)");
  add_connection_options(*c.jobs, o);
  c.jobs->add_option("--state", o.state, "Only jobs in this state (or 'paused')")->check(CLI::IsMember(kJobFilters));
  c.jobs->add_flag("--json", o.json, "The API's job objects as JSON");

  c.job = app.add_subcommand("job", "Pause, resume, cancel, requeue failed tasks of, or delete jobs");
  add_connection_options(*c.job, o);
  c.job->add_option("action", o.action, "pause | resume | cancel | requeue-failed | delete")
      ->required()
      ->check(CLI::IsMember(kJobActions));
  c.job->add_option("ids", o.ids, "Job ids");
  c.job->add_option("--state", o.state, "Also every job in this state (or 'paused')")
      ->check(CLI::IsMember(kJobFilters));
  c.job->add_flag("--yes", o.yes, "Confirm a delete of every job in --state");

  c.workers = app.add_subcommand("workers", "List the workers the server knows (a table, or --json)");
  add_connection_options(*c.workers, o);
  c.workers->add_flag("--json", o.json, "The API's worker objects as JSON");

  c.worker = app.add_subcommand("worker", "Drain (after the current task) or remove workers");
  add_connection_options(*c.worker, o);
  c.worker->add_option("action", o.action, "drain | remove")->required()->check(CLI::IsMember(kWorkerActions));
  c.worker->add_option("ids", o.ids, "Worker ids")->required();
  return c;
}

int run_admin(const AdminCommands& c, const AdminOptions& o) {
  try {
    const HttpClient http(o.server, read_token_file(o.token_file), o.ca_file);
    if (*c.jobs) return list_jobs(http, o);
    if (*c.workers) return list_workers(http, o);
    return apply_action(http, *c.job ? "job" : "worker", o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  }
}

}  // namespace envgrid

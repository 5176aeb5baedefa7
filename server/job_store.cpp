#include "server/job_store.h"

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <set>

#include "common/lightgrid/learning.h"
#include "common/render/renderer.h"
#include "common/util/log.h"

namespace envgrid {

using json = nlohmann::json;

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string random_hex(size_t bytes) {
  std::vector<unsigned char> b(bytes);
  int fd = ::open("/dev/urandom", O_RDONLY);
  if (fd < 0 || ::read(fd, b.data(), bytes) != ssize_t(bytes)) throw std::runtime_error("cannot read /dev/urandom");
  ::close(fd);
  static const char* d = "0123456789abcdef";
  std::string s;
  for (unsigned char c : b) {
    s += d[c >> 4];
    s += d[c & 15];
  }
  return s;
}

std::string rfc3339(double t) {
  std::time_t s = std::time_t(t);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

JobStore::JobStore(const std::string& db_path, LeasePolicy policy) : db_(db_path), policy_(policy) {
  db_.exec(R"(
    CREATE TABLE IF NOT EXISTS jobs(id TEXT PRIMARY KEY, seq INTEGER, state TEXT NOT NULL, request TEXT NOT NULL,
      priority INTEGER, grid_key TEXT, grid_digest TEXT, cache_hit INTEGER DEFAULT 0, learn_seconds REAL,
      image_digest TEXT, created REAL, started REAL, finished REAL, error TEXT);
    CREATE TABLE IF NOT EXISTS tasks(id TEXT PRIMARY KEY, job_id TEXT NOT NULL REFERENCES jobs(id), kind TEXT NOT NULL,
      ord INTEGER, x0 INTEGER, y0 INTEGER, x1 INTEGER, y1 INTEGER, state TEXT NOT NULL, lease_id TEXT, worker_id TEXT,
      lease_expires REAL, result TEXT, seconds REAL DEFAULT 0, samples INTEGER DEFAULT 0, progress REAL DEFAULT 0);
    CREATE INDEX IF NOT EXISTS tasks_by_state ON tasks(state, job_id);
    CREATE TABLE IF NOT EXISTS task_failures(task_id TEXT, job_id TEXT, worker_id TEXT, message TEXT, at REAL);
    CREATE TABLE IF NOT EXISTS workers(id TEXT PRIMARY KEY, name TEXT, threads INTEGER, registered REAL, last_seen REAL);
    CREATE TABLE IF NOT EXISTS grid_cache(key TEXT PRIMARY KEY, digest TEXT NOT NULL, learn_seconds REAL);
    CREATE TABLE IF NOT EXISTS counters(name TEXT PRIMARY KEY, value INTEGER);
  )");
  // Columns added after the first release: a state folder from before gets them (SQLite has no ADD
  // COLUMN IF NOT EXISTS).
  bool has_draining = false;
  for (const auto& r : db_.query("PRAGMA table_info(workers)")) has_draining |= SqliteDb::as_text(r[1]) == "draining";
  if (!has_draining) db_.exec("ALTER TABLE workers ADD COLUMN draining INTEGER DEFAULT 0");
}

std::string JobStore::create_job(const JobRequest& r, const std::string& grid_key) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string id = "job-" + random_hex(8);
  const double t = now_seconds();
  std::string cached;
  double cached_learn = 0;
  // The prepass (learning, and the light cache) runs for the adaptive sampler or gi = lightcache.
  bool adaptive = r.frame.sampler == "adaptive" || r.frame.gi == "lightcache";
  if (adaptive) {
    auto rows = db_.query("SELECT digest, learn_seconds FROM grid_cache WHERE key=?", {grid_key});
    if (!rows.empty()) {
      cached = SqliteDb::as_text(rows[0][0]);
      cached_learn = SqliteDb::as_real(rows[0][1]);
    }
  }
  db_.exec("BEGIN IMMEDIATE");
  try {
    int64_t seq = SqliteDb::as_int(db_.query("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs")[0][0]);
    db_.query(
        "INSERT INTO jobs(id, seq, state, request, priority, grid_key, grid_digest, cache_hit, learn_seconds, created) "
        "VALUES(?,?,?,?,?,?,?,?,?,?)",
        {id, seq, std::string("queued"), to_json(r).dump(), int64_t(r.priority), grid_key,
         cached.empty() ? SqlValue(nullptr) : SqlValue(cached), int64_t(!cached.empty()),
         cached.empty() ? SqlValue(nullptr) : SqlValue(cached_learn), t});
    const bool needs_learning = adaptive && cached.empty();
    if (needs_learning) {
      // Learning is split into parts that any workers learn at once (x0, x1 = the part's path range), then
      // one merge task adds them up and builds the blob: integer sums, so the same bits for any split.
      // Parts never straddle a learning round (rounds are what the stopping rule adds up, in order).
      const uint64_t paths = std::max<uint64_t>(1, r.frame.learn_paths);
      std::vector<std::pair<uint64_t, uint64_t>> ranges;
      // --learn-parts counts the frame's parts: spread over the rounds, at least one each.
      const int rounds = learn_round_count(paths);
      const uint64_t per_round = uint64_t((std::max(1, policy_.learn_parts) + rounds - 1) / rounds);
      for (int round = 0; round < rounds; ++round) {
        const uint64_t begin = learn_round_begin(paths, round), end = learn_round_begin(paths, round + 1);
        const uint64_t parts = std::clamp<uint64_t>(per_round, 1, end - begin);
        for (uint64_t k = 0; k < parts; ++k)
          ranges.push_back({begin + k * (end - begin) / parts, begin + (k + 1) * (end - begin) / parts});
      }
      // With gi = brute learning may stop early: rounds from kLearnMinRounds on wait ('blocked', y0 = the
      // round) until the rounds before them are in and the stopping rule asks for more (complete()).
      const bool may_stop = learning_may_stop_early(r.frame.learn_settings());
      for (size_t k = 0; k < ranges.size(); ++k) {
        const int round = int(ranges[k].first / learn_round_paths(paths));
        db_.query(
            "INSERT INTO tasks(id, job_id, kind, ord, x0, y0, x1, state) VALUES(?,?,?,?,?,?,?,?)",
            {id + "-learn-part-" + std::to_string(k), id, std::string("learn_part"),
             int64_t(k) - int64_t(ranges.size()) - 1, int64_t(ranges[k].first), int64_t(round),
             int64_t(ranges[k].second), std::string(may_stop && round >= kLearnMinRounds ? "blocked" : "queued")});
      }
      db_.query("INSERT INTO tasks(id, job_id, kind, ord, state) VALUES(?,?,?,?,?)",
                {id + "-learn", id, std::string("learn"), int64_t(-1), std::string("blocked")});
    }
    auto buckets = split_into_buckets(r.frame.width, r.frame.height, r.frame.bucket);
    for (size_t i = 0; i < buckets.size(); ++i) {
      const auto& b = buckets[i];
      db_.query("INSERT INTO tasks(id, job_id, kind, ord, x0, y0, x1, y1, state) VALUES(?,?,?,?,?,?,?,?,?)",
                {id + "-tile-" + std::to_string(i), id, std::string("tile"), int64_t(i), int64_t(b.x0), int64_t(b.y0),
                 int64_t(b.x1), int64_t(b.y1), std::string(needs_learning ? "blocked" : "queued")});
    }
    if (!cached.empty())
      db_.query(
          "INSERT INTO counters(name, value) VALUES('grid_cache_hits', 1) "
          "ON CONFLICT(name) DO UPDATE SET value = value + 1");
    db_.exec("COMMIT");
  } catch (...) {
    db_.exec("ROLLBACK");
    throw;
  }
  log_info("job created", {{"job", id}, {"grid_cache_hit", cached.empty() ? "false" : "true"}});
  return id;
}

std::optional<json> JobStore::job_json(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query(
      "SELECT id, state, request, grid_digest, cache_hit, learn_seconds, image_digest, created, started, "
      "finished, error FROM jobs WHERE id=?",
      {id});
  if (rows.empty()) return std::nullopt;
  const auto& r = rows[0];
  json j;
  j["id"] = SqliteDb::as_text(r[0]);
  j["state"] = SqliteDb::as_text(r[1]);
  j["request"] = json::parse(SqliteDb::as_text(r[2]));
  j["grid"] = {{"digest", SqliteDb::is_null(r[3]) ? json(nullptr) : json(SqliteDb::as_text(r[3]))},
               {"cache_hit", SqliteDb::as_int(r[4]) != 0}};
  j["learn_seconds"] = SqliteDb::is_null(r[5]) ? json(nullptr) : json(SqliteDb::as_real(r[5]));
  j["image_digest"] = SqliteDb::is_null(r[6]) ? json(nullptr) : json(SqliteDb::as_text(r[6]));
  j["created_at"] = rfc3339(SqliteDb::as_real(r[7]));
  j["started_at"] = SqliteDb::is_null(r[8]) ? json(nullptr) : json(rfc3339(SqliteDb::as_real(r[8])));
  j["finished_at"] = SqliteDb::is_null(r[9]) ? json(nullptr) : json(rfc3339(SqliteDb::as_real(r[9])));
  auto tiles = db_.query(
      "SELECT COUNT(*), SUM(state='done'), COALESCE(SUM(CASE WHEN state='done' THEN samples END), 0), "
      "COALESCE(SUM(CASE WHEN state='done' THEN seconds END), 0) FROM tasks WHERE job_id=? AND kind='tile'",
      {id});
  int64_t total = SqliteDb::as_int(tiles[0][0]), done = SqliteDb::as_int(tiles[0][1]);
  double samples = SqliteDb::as_real(tiles[0][2]);
  j["tiles_total"] = total;
  j["tiles_done"] = done;
  // Learning's progress: its parts (finished, and the fractions that running parts reported).
  auto learn = db_.query(
      "SELECT COUNT(*), SUM(state='done'), COALESCE(SUM(CASE WHEN state='done' THEN 1 ELSE progress END), 0) "
      "FROM tasks WHERE job_id=? AND kind='learn_part'",
      {id});
  const int64_t parts = SqliteDb::as_int(learn[0][0]);
  j["learn_parts_total"] = parts;
  j["learn_parts_done"] = SqliteDb::as_int(learn[0][1]);
  j["learn_progress"] = parts > 0 ? json(SqliteDb::as_real(learn[0][2]) / double(parts)) : json(nullptr);
  double started = SqliteDb::as_real(r[8]);
  double end = SqliteDb::is_null(r[9]) ? now_seconds() : SqliteDb::as_real(r[9]);
  double wall = started > 0 ? std::max(1e-3, end - started) : 0;
  j["samples_per_second"] = wall > 0 ? samples / wall : 0.0;
  j["eta_seconds"] =
      (done > 0 && done < total && wall > 0) ? json(wall * double(total - done) / double(done)) : json(nullptr);
  json workers = json::array();
  for (const auto& w : db_.query(
           "SELECT DISTINCT worker_id FROM tasks WHERE job_id=? AND state='done' AND worker_id IS NOT NULL", {id}))
    workers.push_back(SqliteDb::as_text(w[0]));
  j["workers"] = workers;
  json errors = json::array();
  for (const auto& e :
       db_.query("SELECT task_id, worker_id, message FROM task_failures WHERE job_id=? ORDER BY at", {id}))
    errors.push_back(
        {{"task", SqliteDb::as_text(e[0])}, {"worker", SqliteDb::as_text(e[1])}, {"message", SqliteDb::as_text(e[2])}});
  if (!SqliteDb::is_null(r[10]))
    errors.push_back({{"task", ""}, {"worker", ""}, {"message", SqliteDb::as_text(r[10])}});
  j["errors"] = errors;
  return j;
}

json JobStore::jobs_json() {
  std::vector<std::string> ids;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& r : db_.query("SELECT id FROM jobs ORDER BY seq")) ids.push_back(SqliteDb::as_text(r[0]));
  }
  json list = json::array();
  for (const auto& id : ids)
    if (auto j = job_json(id)) list.push_back(*j);
  return {{"jobs", list}};
}

int JobStore::cancel_job(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT state FROM jobs WHERE id=?", {id});
  if (rows.empty()) return 404;
  std::string state = SqliteDb::as_text(rows[0][0]);
  if (state == "completed" || state == "failed" || state == "canceled") return 409;
  db_.query("UPDATE jobs SET state='canceled', finished=? WHERE id=?", {now_seconds(), id});
  db_.query("UPDATE tasks SET state='canceled' WHERE job_id=? AND state IN ('blocked','queued','leased')", {id});
  log_info("job canceled", {{"job", id}});
  return 200;
}

std::string JobStore::register_worker(const std::string& name, int threads) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::string id = "worker-" + random_hex(6);
  double t = now_seconds();
  db_.query("INSERT INTO workers(id, name, threads, registered, last_seen) VALUES(?,?,?,?,?)",
            {id, name, int64_t(threads), t, t});
  log_info("worker registered", {{"worker", id}, {"name", name}, {"threads", std::to_string(threads)}});
  return id;
}

bool JobStore::drain_worker(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (db_.query("SELECT 1 FROM workers WHERE id=?", {id}).empty()) return false;
  db_.query("UPDATE workers SET draining=1 WHERE id=?", {id});
  log_info("worker draining", {{"worker", id}});
  return true;
}

JobStore::WorkerState JobStore::worker_state(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT draining FROM workers WHERE id=?", {id});
  if (rows.empty()) return WorkerState::unknown;
  const bool draining = !SqliteDb::is_null(rows[0][0]) && SqliteDb::as_int(rows[0][0]) != 0;
  return draining ? WorkerState::draining : WorkerState::active;
}

int JobStore::expire_leases_locked() {
  db_.query("UPDATE tasks SET state='queued', lease_id=NULL, progress=0 WHERE state='leased' AND lease_expires < ?",
            {now_seconds()});
  int n = int(db_.changes());
  if (n > 0) {
    db_.query(
        "INSERT INTO counters(name, value) VALUES('lease_expiries', ?) "
        "ON CONFLICT(name) DO UPDATE SET value = value + excluded.value",
        {int64_t(n)});
    log_warn("leases expired, tasks back in the queue", {{"count", std::to_string(n)}});
  }
  return n;
}

int JobStore::expire_leases() {
  std::lock_guard<std::mutex> lock(mutex_);
  return expire_leases_locked();
}

std::optional<LeasedTask> JobStore::lease(const std::string& worker_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  expire_leases_locked();
  db_.query("UPDATE workers SET last_seen=? WHERE id=?", {now_seconds(), worker_id});
  // A task this worker already holds is handed out again (leasing is idempotent).
  auto rows = db_.query(
      "SELECT t.id, t.kind, t.job_id, t.x0, t.y0, t.x1, t.y1, j.request, j.grid_digest, t.lease_id FROM tasks t "
      "JOIN jobs j ON j.id = t.job_id "
      "WHERE ((t.state='queued') OR (t.state='leased' AND t.worker_id=?)) "
      "AND j.state IN ('queued','learning','rendering') "
      "AND NOT EXISTS (SELECT 1 FROM task_failures f WHERE f.task_id=t.id AND f.worker_id=?) "
      "AND (SELECT COUNT(*) FROM task_failures f WHERE f.job_id=t.job_id AND f.worker_id=?) < ? "
      "ORDER BY (t.state='leased') DESC, j.priority DESC, j.seq ASC, t.ord ASC LIMIT 1",
      {worker_id, worker_id, worker_id, int64_t(policy_.max_worker_failures)});
  if (rows.empty()) return std::nullopt;
  const auto& r = rows[0];
  LeasedTask t;
  t.task_id = SqliteDb::as_text(r[0]);
  t.kind = SqliteDb::as_text(r[1]);
  t.job_id = SqliteDb::as_text(r[2]);
  t.rect = {int(SqliteDb::as_int(r[3])), int(SqliteDb::as_int(r[4])), int(SqliteDb::as_int(r[5])),
            int(SqliteDb::as_int(r[6]))};
  t.job = json::parse(SqliteDb::as_text(r[7]));
  t.grid_digest = SqliteDb::as_text(r[8]);
  t.lease_id = SqliteDb::is_null(r[9]) ? "lease-" + random_hex(8) : SqliteDb::as_text(r[9]);
  if (t.kind == "learn_part") t.paths = {uint64_t(SqliteDb::as_int(r[3])), uint64_t(SqliteDb::as_int(r[5]))};
  if (t.kind == "learn")
    for (const auto& p :
         db_.query("SELECT result FROM tasks WHERE job_id=? AND kind='learn_part' ORDER BY ord", {t.job_id}))
      t.parts.push_back(SqliteDb::as_text(p[0]));
  double t_now = now_seconds();
  db_.query("UPDATE tasks SET state='leased', lease_id=?, worker_id=?, lease_expires=? WHERE id=?",
            {t.lease_id, worker_id, t_now + policy_.lease_seconds, t.task_id});
  db_.query("UPDATE jobs SET started=COALESCE(started, ?) WHERE id=?", {t_now, t.job_id});
  refresh_job_state_locked(t.job_id);
  return t;
}

void JobStore::refresh_job_state_locked(const std::string& job_id) {
  auto rows = db_.query("SELECT state FROM jobs WHERE id=?", {job_id});
  if (rows.empty()) return;
  std::string state = SqliteDb::as_text(rows[0][0]);
  if (state != "queued" && state != "learning" && state != "rendering") return;
  const bool learning_pending =
      !db_.query("SELECT 1 FROM tasks WHERE job_id=? AND kind IN ('learn','learn_part') AND state!='done' LIMIT 1",
                 {job_id})
           .empty();
  bool any_leased =
      !db_.query("SELECT 1 FROM tasks WHERE job_id=? AND state IN ('leased','done') LIMIT 1", {job_id}).empty();
  std::string next = learning_pending ? (any_leased ? "learning" : "queued") : (any_leased ? "rendering" : "queued");
  if (!learning_pending &&
      !db_.query("SELECT 1 FROM tasks WHERE job_id=? AND kind='tile' AND state='done' LIMIT 1", {job_id}).empty())
    next = "rendering";
  if (next != state) db_.query("UPDATE jobs SET state=? WHERE id=?", {next, job_id});
}

int JobStore::heartbeat(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                        double progress) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query(
      "SELECT t.state, t.lease_id, t.worker_id, j.state FROM tasks t JOIN jobs j ON j.id=t.job_id "
      "WHERE t.id=?",
      {task_id});
  if (rows.empty()) return 404;
  if (SqliteDb::as_text(rows[0][3]) == "canceled") return 410;
  if (SqliteDb::as_text(rows[0][0]) != "leased" || SqliteDb::as_text(rows[0][1]) != lease_id ||
      SqliteDb::as_text(rows[0][2]) != worker_id)
    return 409;
  double t = now_seconds();
  db_.query("UPDATE tasks SET lease_expires=?, progress=? WHERE id=?", {t + policy_.lease_seconds, progress, task_id});
  db_.query("UPDATE workers SET last_seen=? WHERE id=?", {t, worker_id});
  return 200;
}

void JobStore::learning_rounds_in_locked(const std::string& job_id, const json& request) {
  // Every released part is done: either learning stops here (the unreleased rounds are dropped) or the
  // next round is released. Decided inside the completion's transaction, so a crash cannot lose it.
  const bool waiting =
      !db_.query("SELECT 1 FROM tasks WHERE job_id=? AND kind='learn_part' AND state='blocked' LIMIT 1", {job_id})
           .empty();
  bool stop = !waiting;
  if (waiting && learning_stops_) {
    std::vector<std::string> parts;
    for (const auto& p : db_.query("SELECT result FROM tasks WHERE job_id=? AND kind='learn_part' AND state='done' "
                                   "ORDER BY x0",
                                   {job_id}))
      parts.push_back(SqliteDb::as_text(p[0]));
    try {
      stop = learning_stops_(request, parts);
    } catch (const std::exception& e) {
      // The merge will name the problem; meanwhile learning goes on as if the rule had asked for more.
      log_error("learning: the stopping rule could not read the parts", {{"job", job_id}, {"error", e.what()}});
    }
  }
  if (stop) {
    if (waiting) {
      db_.query("DELETE FROM tasks WHERE job_id=? AND kind='learn_part' AND state='blocked'", {job_id});
      log_info("learning converged", {{"job", job_id}, {"parts_skipped", std::to_string(db_.changes())}});
    }
    db_.query("UPDATE tasks SET state='queued' WHERE job_id=? AND kind='learn' AND state='blocked'", {job_id});
  } else {
    db_.query(
        "UPDATE tasks SET state='queued' WHERE job_id=? AND kind='learn_part' AND state='blocked' AND y0 = "
        "(SELECT MIN(y0) FROM tasks WHERE job_id=? AND kind='learn_part' AND state='blocked')",
        {job_id, job_id});
  }
}

JobStore::Completion JobStore::complete(
    const std::string& task_id, const std::string& worker_id, const std::string& lease_id, const std::string& result,
    double seconds, int64_t samples,
    const std::function<std::string(const std::string&, const json&, const PixelRect&, const PathRange&,
                                    const std::string&)>& validate) {
  Completion c;
  std::string kind, job_id, state, stored;
  json request;
  PixelRect rect;
  PathRange paths;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto rows = db_.query(
        "SELECT t.state, t.lease_id, t.result, t.kind, t.job_id, t.x0, t.y0, t.x1, t.y1, j.request, j.state "
        "FROM tasks t JOIN jobs j ON j.id=t.job_id WHERE t.id=?",
        {task_id});
    if (rows.empty()) return {404, "unknown task " + task_id, ""};
    const auto& r = rows[0];
    state = SqliteDb::as_text(r[0]);
    stored = SqliteDb::as_text(r[2]);
    kind = SqliteDb::as_text(r[3]);
    job_id = SqliteDb::as_text(r[4]);
    rect = {int(SqliteDb::as_int(r[5])), int(SqliteDb::as_int(r[6])), int(SqliteDb::as_int(r[7])),
            int(SqliteDb::as_int(r[8]))};
    if (kind == "learn_part") paths = {uint64_t(SqliteDb::as_int(r[5])), uint64_t(SqliteDb::as_int(r[7]))};
    request = json::parse(SqliteDb::as_text(r[9]));
    if (SqliteDb::as_text(r[10]) == "canceled") return {410, "job canceled", ""};
    if (state == "done") {
      if (stored == result) return {200, "already done (duplicate ignored)", ""};
      log_error("nondeterminism: a finished task was completed with a different result",
                {{"task", task_id}, {"stored", stored}, {"received", result}, {"worker", worker_id}});
      return {409, "task " + task_id + " is already done with a different result", ""};
    }
    (void)lease_id;  // a late result from an expired lease is still a correct, deterministic result
  }
  // Validation reads files: outside the lock.
  std::string why = validate(kind, request, rect, paths, result);
  if (!why.empty()) return {422, why, ""};
  std::lock_guard<std::mutex> lock(mutex_);
  auto again = db_.query("SELECT state, result FROM tasks WHERE id=?", {task_id});
  if (SqliteDb::as_text(again[0][0]) == "done")
    return SqliteDb::as_text(again[0][1]) == result
               ? Completion{200, "already done", ""}
               : Completion{409, "task " + task_id + " is already done with a different result", ""};
  db_.exec("BEGIN IMMEDIATE");
  try {
    db_.query("UPDATE tasks SET state='done', result=?, worker_id=?, seconds=?, samples=?, progress=1 WHERE id=?",
              {result, worker_id, seconds, samples, task_id});
    if (kind == "learn_part") {
      if (SqliteDb::as_int(db_.query("SELECT COUNT(*) FROM tasks WHERE job_id=? AND kind='learn_part' "
                                     "AND state NOT IN ('done','blocked')",
                                     {job_id})[0][0]) == 0)
        learning_rounds_in_locked(job_id, request);
    } else if (kind == "learn") {
      // Learning's cost is the compute time of its parts and the merge (the parts ran side by side).
      const double learn_seconds =
          seconds +
          SqliteDb::as_real(db_.query(
              "SELECT COALESCE(SUM(seconds), 0) FROM tasks WHERE job_id=? AND kind='learn_part'", {job_id})[0][0]);
      db_.query("UPDATE jobs SET grid_digest=?, learn_seconds=? WHERE id=?", {result, learn_seconds, job_id});
      auto key = db_.query("SELECT grid_key FROM jobs WHERE id=?", {job_id});
      db_.query("INSERT OR REPLACE INTO grid_cache(key, digest, learn_seconds) VALUES(?,?,?)",
                {SqliteDb::as_text(key[0][0]), result, learn_seconds});
      db_.query("UPDATE tasks SET state='queued' WHERE job_id=? AND state='blocked'", {job_id});
    } else {
      auto left = db_.query("SELECT COUNT(*) FROM tasks WHERE job_id=? AND kind='tile' AND state!='done'", {job_id});
      if (SqliteDb::as_int(left[0][0]) == 0) {
        db_.query("UPDATE jobs SET state='assembling' WHERE id=?", {job_id});
        c.job_ready_to_assemble = job_id;
      }
    }
    db_.exec("COMMIT");
  } catch (...) {
    db_.exec("ROLLBACK");
    throw;
  }
  if (c.job_ready_to_assemble.empty()) refresh_job_state_locked(job_id);
  return c;
}

int JobStore::fail(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                   const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT state, lease_id, job_id FROM tasks WHERE id=?", {task_id});
  if (rows.empty()) return 404;
  if (SqliteDb::as_text(rows[0][0]) != "leased" || SqliteDb::as_text(rows[0][1]) != lease_id) return 409;
  const std::string job_id = SqliteDb::as_text(rows[0][2]);
  db_.query("INSERT INTO task_failures(task_id, job_id, worker_id, message, at) VALUES(?,?,?,?,?)",
            {task_id, job_id, worker_id, message.substr(0, 4000), now_seconds()});
  auto distinct = db_.query("SELECT COUNT(DISTINCT worker_id) FROM task_failures WHERE task_id=?", {task_id});
  log_warn("task failed on a worker", {{"task", task_id}, {"worker", worker_id}, {"message", message}});
  if (SqliteDb::as_int(distinct[0][0]) >= policy_.max_task_failures) {
    db_.query("UPDATE tasks SET state='failed', lease_id=NULL WHERE id=?", {task_id});
    db_.query("UPDATE jobs SET state='failed', finished=?, error=? WHERE id=?",
              {now_seconds(),
               "task " + task_id + " failed on " + std::to_string(policy_.max_task_failures) + " workers", job_id});
    db_.query("UPDATE tasks SET state='canceled' WHERE job_id=? AND state IN ('blocked','queued','leased')", {job_id});
    log_error("job failed", {{"job", job_id}, {"task", task_id}});
  } else {
    db_.query("UPDATE tasks SET state='queued', lease_id=NULL, worker_id=NULL WHERE id=?", {task_id});
    // No worker left that may take it: fail the job rather than leave it stuck.
    auto eligible = db_.query(
        "SELECT COUNT(*) FROM workers w WHERE NOT EXISTS (SELECT 1 FROM task_failures f WHERE f.task_id=? AND "
        "f.worker_id=w.id) "
        "AND (SELECT COUNT(*) FROM task_failures f WHERE f.job_id=? AND f.worker_id=w.id) < ? AND w.last_seen > ?",
        {task_id, job_id, int64_t(policy_.max_worker_failures), now_seconds() - 600});
    if (SqliteDb::as_int(eligible[0][0]) == 0) {
      db_.query("UPDATE jobs SET state='failed', finished=?, error=? WHERE id=?",
                {now_seconds(), std::string("no worker left that may run task ") + task_id, job_id});
      db_.query("UPDATE tasks SET state='canceled' WHERE job_id=? AND state IN ('blocked','queued','leased')",
                {job_id});
    }
  }
  return 200;
}

std::vector<TileRecord> JobStore::finished_tiles(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<TileRecord> out;
  for (const auto& r :
       db_.query("SELECT x0, y0, x1, y1, result FROM tasks WHERE job_id=? AND kind='tile' AND state='done'", {job_id}))
    out.push_back({{int(SqliteDb::as_int(r[0])), int(SqliteDb::as_int(r[1])), int(SqliteDb::as_int(r[2])),
                    int(SqliteDb::as_int(r[3]))},
                   SqliteDb::as_text(r[4])});
  return out;
}

void JobStore::set_assembled(const std::string& job_id, const std::string& image_digest) {
  std::lock_guard<std::mutex> lock(mutex_);
  db_.query("UPDATE jobs SET state='completed', image_digest=?, finished=? WHERE id=?",
            {image_digest, now_seconds(), job_id});
  log_info("job completed", {{"job", job_id}, {"image", image_digest}});
}

void JobStore::set_job_failed(const std::string& job_id, const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  db_.query("UPDATE jobs SET state='failed', finished=?, error=? WHERE id=?", {now_seconds(), message, job_id});
  db_.query("UPDATE tasks SET state='canceled' WHERE job_id=? AND state IN ('blocked','queued','leased')", {job_id});
  log_error("job failed", {{"job", job_id}, {"message", message}});
}

std::vector<std::string> JobStore::jobs_to_assemble() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> out;
  for (const auto& r : db_.query("SELECT id FROM jobs WHERE state='assembling'"))
    out.push_back(SqliteDb::as_text(r[0]));
  return out;
}

json JobStore::metrics() {
  std::lock_guard<std::mutex> lock(mutex_);
  // Every section an object even when empty (a fresh server, no counter bumped yet): readers call
  // value() on them, which throws on null.
  json m = {{"jobs", json::object()}, {"tasks", json::object()}, {"counters", json::object()}};
  for (const auto& r : db_.query("SELECT state, COUNT(*) FROM jobs GROUP BY state"))
    m["jobs"][SqliteDb::as_text(r[0])] = SqliteDb::as_int(r[1]);
  for (const auto& r : db_.query("SELECT state, COUNT(*) FROM tasks GROUP BY state"))
    m["tasks"][SqliteDb::as_text(r[0])] = SqliteDb::as_int(r[1]);
  m["workers"] =
      SqliteDb::as_int(db_.query("SELECT COUNT(*) FROM workers WHERE last_seen > ?", {now_seconds() - 120})[0][0]);
  for (const auto& r : db_.query("SELECT name, value FROM counters"))
    m["counters"][SqliteDb::as_text(r[0])] = SqliteDb::as_int(r[1]);
  return m;
}

}  // namespace envgrid

#include "server/job_store.h"

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <map>
#include <set>

#include "common/lightgrid/learning.h"
#include "common/render/renderer.h"
#include "common/util/log.h"

namespace envgrid {

namespace {
// A job in one of these states takes no more work (and may be deleted).
bool job_ended(const std::string& state) { return state == "completed" || state == "failed" || state == "canceled"; }
}  // namespace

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
  auto has_column = [&](const char* table, const char* column) {
    for (const auto& r : db_.query(std::string("PRAGMA table_info(") + table + ")"))
      if (SqliteDb::as_text(r[1]) == column) return true;
    return false;
  };
  if (!has_column("workers", "draining")) db_.exec("ALTER TABLE workers ADD COLUMN draining INTEGER DEFAULT 0");
  if (!has_column("tasks", "frame")) db_.exec("ALTER TABLE tasks ADD COLUMN frame INTEGER DEFAULT 0");
  if (!has_column("jobs", "paused")) db_.exec("ALTER TABLE jobs ADD COLUMN paused INTEGER DEFAULT 0");
  if (!has_column("workers", "version")) db_.exec("ALTER TABLE workers ADD COLUMN version TEXT");
  // Frames (issue 12): a job renders one or more; each has its grid (learned by itself, by an earlier
  // frame with the same learning inputs: learn_frame, or from the cache) and its assembled image.
  // State: active -> assembling -> completed; active -> failed | canceled.
  db_.exec(R"(
    CREATE TABLE IF NOT EXISTS frames(job_id TEXT NOT NULL, frame INTEGER NOT NULL, ord INTEGER, learn_frame INTEGER,
      grid_key TEXT, grid_digest TEXT, cache_hit INTEGER DEFAULT 0, learn_seconds REAL, image_digest TEXT,
      state TEXT NOT NULL, error TEXT, finished REAL, PRIMARY KEY(job_id, frame));
    CREATE INDEX IF NOT EXISTS tasks_by_frame ON tasks(job_id, frame, kind, state);
    CREATE INDEX IF NOT EXISTS tasks_by_job_order ON tasks(job_id, state, ord);
    CREATE INDEX IF NOT EXISTS tasks_by_job_kind ON tasks(job_id, kind, state);
    CREATE INDEX IF NOT EXISTS task_failures_by_task ON task_failures(task_id, worker_id);
  )");
  // A state folder from before frames: each job is one frame, numbered 0.
  db_.exec(R"(
    INSERT INTO frames(job_id, frame, ord, learn_frame, grid_key, grid_digest, cache_hit, learn_seconds, image_digest,
      state)
    SELECT id, 0, 0, CASE WHEN cache_hit = 0 THEN 0 END, grid_key, grid_digest, cache_hit, learn_seconds, image_digest,
      CASE WHEN state IN ('completed', 'assembling', 'failed', 'canceled') THEN state ELSE 'active' END
    FROM jobs WHERE NOT EXISTS (SELECT 1 FROM frames f WHERE f.job_id = jobs.id);
  )");
}

std::string JobStore::create_job(const JobRequest& r, const std::vector<std::string>& grid_keys) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::vector<int> frames = r.frame_numbers();
  if (grid_keys.size() != frames.size()) throw std::logic_error("create_job: one grid key per frame");
  const std::string id = "job-" + random_hex(8);
  const double t = now_seconds();
  // The prepass (learning, and the light cache) runs for the adaptive sampler or gi = lightcache.
  const bool prepass = r.frame.sampler == "adaptive" || r.frame.gi == "lightcache";
  const auto buckets = split_into_buckets(r.frame.width, r.frame.height, r.frame.bucket);
  // Learning is split into parts that any workers learn at once (x0, x1 = the part's path range), then
  // one merge task adds them up and builds the blob: integer sums, so the same bits for any split.
  // Parts never straddle a learning round (rounds are what the stopping rule adds up, in order).
  const uint64_t paths = std::max<uint64_t>(1, r.frame.learn_paths);
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  {
    // --learn-parts counts a frame's parts: spread over the rounds, at least one each.
    const int rounds = learn_round_count(paths);
    const uint64_t per_round = uint64_t((std::max(1, policy_.learn_parts) + rounds - 1) / rounds);
    for (int round = 0; round < rounds; ++round) {
      const uint64_t begin = learn_round_begin(paths, round), end = learn_round_begin(paths, round + 1);
      const uint64_t parts = std::clamp<uint64_t>(per_round, 1, end - begin);
      for (uint64_t k = 0; k < parts; ++k)
        ranges.push_back({begin + k * (end - begin) / parts, begin + (k + 1) * (end - begin) / parts});
    }
  }
  // With gi = brute learning may stop early: rounds from kLearnMinRounds on wait ('blocked', y0 = the
  // round) until the rounds before them are in and the stopping rule asks for more (complete()).
  const bool may_stop = learning_may_stop_early(r.frame.learn_settings());
  // Tasks are leased in `ord` order: frame by frame, each frame's learning before its tiles (a worker
  // with nothing of frame k left to do learns frame k + 1 meanwhile).
  const int64_t stride = int64_t(ranges.size() + 1 + buckets.size());
  std::map<std::string, int> learned_by;  // grid key -> the frame of this job that learns it
  int cache_hits = 0, reused = 0, learned = 0;
  db_.transaction([&] {
    int64_t seq = SqliteDb::as_int(db_.query("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs")[0][0]);
    db_.query(
        "INSERT INTO jobs(id, seq, state, request, priority, grid_key, cache_hit, created) VALUES(?,?,?,?,?,?,?,?)",
        {id, seq, std::string("queued"), to_json(r).dump(), int64_t(r.priority), grid_keys[0], int64_t(0), t});
    for (size_t fi = 0; fi < frames.size(); ++fi) {
      const int frame = frames[fi];
      const std::string& key = grid_keys[fi];
      // Task ids of a still job are as they always were; a range's carry the frame.
      const std::string prefix = r.frames ? id + "-f" + std::to_string(frame) : id;
      const int64_t base = int64_t(fi) * stride;
      std::string cached;
      double cached_learn = 0;
      SqlValue learn_frame = nullptr;
      bool learns_here = false;
      if (prepass) {
        auto rows = db_.query("SELECT digest, learn_seconds FROM grid_cache WHERE key=?", {key});
        if (!rows.empty()) {
          cached = SqliteDb::as_text(rows[0][0]);
          cached_learn = SqliteDb::as_real(rows[0][1]);
          ++cache_hits;
        } else if (auto it = learned_by.find(key); it != learned_by.end()) {
          learn_frame = int64_t(it->second);  // an earlier frame of this range learns the same inputs
          ++reused;
        } else {
          learned_by[key] = frame;
          learn_frame = int64_t(frame);
          learns_here = true;
          ++learned;
        }
      }
      db_.query(
          "INSERT INTO frames(job_id, frame, ord, learn_frame, grid_key, grid_digest, cache_hit, learn_seconds, state) "
          "VALUES(?,?,?,?,?,?,?,?,?)",
          {id, int64_t(frame), int64_t(fi), learn_frame, key, cached.empty() ? SqlValue(nullptr) : SqlValue(cached),
           int64_t(!cached.empty()), cached.empty() ? SqlValue(nullptr) : SqlValue(cached_learn),
           std::string("active")});
      if (learns_here) {
        for (size_t k = 0; k < ranges.size(); ++k) {
          const int round = int(ranges[k].first / learn_round_paths(paths));
          db_.query("INSERT INTO tasks(id, job_id, frame, kind, ord, x0, y0, x1, state) VALUES(?,?,?,?,?,?,?,?,?)",
                    {prefix + "-learn-part-" + std::to_string(k), id, int64_t(frame), std::string("learn_part"),
                     base + int64_t(k), int64_t(ranges[k].first), int64_t(round), int64_t(ranges[k].second),
                     std::string(may_stop && round >= kLearnMinRounds ? "blocked" : "queued")});
        }
        db_.query("INSERT INTO tasks(id, job_id, frame, kind, ord, state) VALUES(?,?,?,?,?,?)",
                  {prefix + "-learn", id, int64_t(frame), std::string("learn"), base + int64_t(ranges.size()),
                   std::string("blocked")});
      }
      const bool waits = prepass && cached.empty();
      for (size_t i = 0; i < buckets.size(); ++i) {
        const auto& b = buckets[i];
        db_.query("INSERT INTO tasks(id, job_id, frame, kind, ord, x0, y0, x1, y1, state) VALUES(?,?,?,?,?,?,?,?,?,?)",
                  {prefix + "-tile-" + std::to_string(i), id, int64_t(frame), std::string("tile"),
                   base + int64_t(ranges.size() + 1 + i), int64_t(b.x0), int64_t(b.y0), int64_t(b.x1), int64_t(b.y1),
                   std::string(waits ? "blocked" : "queued")});
      }
    }
    if (!r.frames && cache_hits > 0) {
      auto f = db_.query("SELECT grid_digest, learn_seconds FROM frames WHERE job_id=?", {id});
      db_.query("UPDATE jobs SET grid_digest=?, learn_seconds=?, cache_hit=1 WHERE id=?", {f[0][0], f[0][1], id});
    }
    if (cache_hits > 0)
      db_.query(
          "INSERT INTO counters(name, value) VALUES('grid_cache_hits', ?) "
          "ON CONFLICT(name) DO UPDATE SET value = value + excluded.value",
          {int64_t(cache_hits)});
    if (reused > 0)
      db_.query(
          "INSERT INTO counters(name, value) VALUES('grids_reused_between_frames', ?) "
          "ON CONFLICT(name) DO UPDATE SET value = value + excluded.value",
          {int64_t(reused)});
  });
  log_info("job created", {{"job", id},
                           {"frames", std::to_string(frames.size())},
                           {"grids_to_learn", std::to_string(learned)},
                           {"grids_reused", std::to_string(reused)},
                           {"grid_cache_hits", std::to_string(cache_hits)}});
  return id;
}

std::optional<json> JobStore::job_json(const std::string& id, bool with_frames) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query(
      "SELECT id, state, request, grid_digest, cache_hit, learn_seconds, image_digest, created, started, "
      "finished, error, paused FROM jobs WHERE id=?",
      {id});
  if (rows.empty()) return std::nullopt;
  const auto& r = rows[0];
  json j;
  j["id"] = SqliteDb::as_text(r[0]);
  j["state"] = SqliteDb::as_text(r[1]);
  j["paused"] = SqliteDb::as_int(r[11]) != 0;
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
      "COALESCE(SUM(CASE WHEN state='done' THEN seconds END), 0), SUM(state='leased'), SUM(state='failed') "
      "FROM tasks WHERE job_id=? AND kind='tile'",
      {id});
  int64_t total = SqliteDb::as_int(tiles[0][0]), done = SqliteDb::as_int(tiles[0][1]);
  double samples = SqliteDb::as_real(tiles[0][2]);
  j["tiles_total"] = total;
  j["tiles_done"] = done;
  // The dashboard's stacked bar: done / running / failed, the rest waiting (queued, or blocked on learning).
  j["tiles_running"] = SqliteDb::as_int(tiles[0][4]);
  j["tiles_failed"] = SqliteDb::as_int(tiles[0][5]);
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
  // Frames: each one's state, tiles, grid (learned by itself, reused from an earlier frame of the range
  // with equal learning inputs, or a cache hit) and image.
  struct FrameTiles {
    int64_t done = 0, total = 0;
    double seconds = 0;
  };
  std::map<int64_t, FrameTiles> frame_tiles;
  for (const auto& t : db_.query("SELECT frame, SUM(state='done'), COUNT(*), COALESCE(SUM(CASE WHEN state='done' "
                                 "THEN seconds END), 0) FROM tasks WHERE job_id=? AND kind='tile' GROUP BY frame",
                                 {id}))
    frame_tiles[SqliteDb::as_int(t[0])] = {SqliteDb::as_int(t[1]), SqliteDb::as_int(t[2]), SqliteDb::as_real(t[3])};
  json frames = json::array();
  int64_t frames_total = 0, frames_done = 0, frames_failed = 0, grids_learned = 0, grids_reused = 0, grids_cached = 0;
  double learn_total = 0;
  for (const auto& f : db_.query("SELECT frame, state, learn_frame, grid_digest, cache_hit, learn_seconds, "
                                 "image_digest, error, finished FROM frames WHERE job_id=? ORDER BY ord",
                                 {id})) {
    const int64_t number = SqliteDb::as_int(f[0]);
    const std::string fstate = SqliteDb::as_text(f[1]);
    const bool cache_hit = SqliteDb::as_int(f[4]) != 0;
    const bool learned_here = !SqliteDb::is_null(f[2]) && SqliteDb::as_int(f[2]) == number;
    frames_done += fstate == "completed";
    frames_failed += fstate == "failed";
    grids_learned += learned_here;
    grids_cached += cache_hit;
    grids_reused += !cache_hit && !SqliteDb::is_null(f[2]) && !learned_here;
    if (learned_here && !SqliteDb::is_null(f[5])) learn_total += SqliteDb::as_real(f[5]);
    ++frames_total;
    if (!with_frames) continue;
    json jf = {
        {"frame", number},
        {"state", fstate},
        {"tiles_done", frame_tiles[number].done},
        {"tiles_total", frame_tiles[number].total},
        {"render_seconds", frame_tiles[number].seconds},
        {"finished_at", SqliteDb::is_null(f[8]) ? json(nullptr) : json(rfc3339(SqliteDb::as_real(f[8])))},
        {"finished_seconds", SqliteDb::is_null(f[8]) ? json(nullptr) : json(SqliteDb::as_real(f[8]))},
        {"grid",
         {{"digest", SqliteDb::is_null(f[3]) ? json(nullptr) : json(SqliteDb::as_text(f[3]))},
          {"cache_hit", cache_hit},
          {"learned_by_frame", SqliteDb::is_null(f[2]) ? json(nullptr) : json(SqliteDb::as_int(f[2]))}}},
        {"learn_seconds", learned_here && !SqliteDb::is_null(f[5]) ? json(SqliteDb::as_real(f[5])) : json(nullptr)},
        {"image_digest", SqliteDb::is_null(f[6]) ? json(nullptr) : json(SqliteDb::as_text(f[6]))}};
    if (!SqliteDb::is_null(f[7])) jf["error"] = SqliteDb::as_text(f[7]);
    frames.push_back(jf);
  }
  if (with_frames) j["frames"] = frames;
  j["frames_total"] = frames_total;
  j["frames_done"] = frames_done;
  j["frames_failed"] = frames_failed;
  j["grids_learned"] = grids_learned;
  j["grids_reused"] = grids_reused;
  j["grid_cache_hits"] = grids_cached;
  if (j["request"].contains("frames") && grids_learned > 0) j["learn_seconds"] = learn_total;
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

json JobStore::jobs_json(bool with_frames) {
  std::vector<std::string> ids;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& r : db_.query("SELECT id FROM jobs ORDER BY seq")) ids.push_back(SqliteDb::as_text(r[0]));
  }
  json list = json::array();
  for (const auto& id : ids)
    if (auto j = job_json(id, with_frames)) list.push_back(*j);
  return {{"jobs", list}};
}

int JobStore::cancel_job(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT state FROM jobs WHERE id=?", {id});
  if (rows.empty()) return 404;
  std::string state = SqliteDb::as_text(rows[0][0]);
  if (job_ended(state)) return 409;
  db_.query("UPDATE jobs SET state='canceled', finished=? WHERE id=?", {now_seconds(), id});
  db_.query("UPDATE tasks SET state='canceled' WHERE job_id=? AND state IN ('blocked','queued','leased')", {id});
  db_.query("UPDATE frames SET state='canceled' WHERE job_id=? AND state IN ('active','assembling')", {id});
  log_info("job canceled", {{"job", id}});
  return 200;
}

std::string JobStore::register_worker(const std::string& name, int threads, const std::string& version) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::string id = "worker-" + random_hex(6);
  double t = now_seconds();
  db_.query("INSERT INTO workers(id, name, threads, registered, last_seen, version) VALUES(?,?,?,?,?,?)",
            {id, name, int64_t(threads), t, t, version.empty() ? SqlValue(nullptr) : SqlValue(version)});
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
  // A task this worker already holds is handed out again (leasing is idempotent); otherwise the first
  // queued task, in (job priority, job order, task order), that this worker has not failed, of an active
  // frame of a job the worker has not failed too often. Two steps, the job and then its first task by the
  // (job_id, state, ord) index, so that a lease costs the same for a job of 10 tasks or of 500 000 (a
  // long frame range): one ORDER BY over every queued task of the farm took 88 ms at 80 000 tasks.
  const std::string columns =
      "SELECT t.id, t.kind, t.job_id, t.x0, t.y0, t.x1, t.y1, j.request, fr.grid_digest, t.lease_id, t.frame "
      "FROM tasks t JOIN jobs j ON j.id = t.job_id JOIN frames fr ON fr.job_id = t.job_id AND fr.frame = t.frame ";
  auto rows = db_.query(columns +
                            "WHERE t.state='leased' AND t.worker_id=? AND j.state IN ('queued','learning','rendering') "
                            "AND fr.state='active' LIMIT 1",
                        {worker_id});
  if (rows.empty()) {
    for (const auto& job :
         db_.query("SELECT j.id FROM jobs j WHERE j.state IN ('queued','learning','rendering') "
                   "AND j.paused=0 AND (SELECT COUNT(*) FROM task_failures tf WHERE tf.job_id=j.id AND "
                   "tf.worker_id=?) < ? ORDER BY j.priority DESC, j.seq ASC",
                   {worker_id, int64_t(policy_.max_worker_failures)})) {
      rows = db_.query(columns +
                           "WHERE t.job_id=? AND t.state='queued' AND fr.state='active' AND NOT EXISTS "
                           "(SELECT 1 FROM task_failures tf WHERE tf.task_id=t.id AND tf.worker_id=?) "
                           "ORDER BY t.ord LIMIT 1",
                       {job[0], worker_id});
      if (!rows.empty()) break;
    }
  }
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
  t.frame = int(SqliteDb::as_int(r[10]));
  if (t.kind == "learn_part") t.paths = {uint64_t(SqliteDb::as_int(r[3])), uint64_t(SqliteDb::as_int(r[5]))};
  if (t.kind == "learn")
    for (const auto& p :
         db_.query("SELECT result FROM tasks WHERE job_id=? AND frame=? AND kind='learn_part' ORDER BY ord",
                   {t.job_id, int64_t(t.frame)}))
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
  auto any = [&](const char* where) {
    return !db_.query(std::string("SELECT 1 FROM tasks WHERE job_id=? AND ") + where + " LIMIT 1", {job_id}).empty();
  };
  // Rendering once a tile is out, or once learning is over and anything ran; learning while only
  // learning has run; queued before anything ran. With frames the states overlap (frame 2 learns
  // while frame 1 renders): a job that renders any frame is rendering.
  const bool learning_pending = any("kind IN ('learn','learn_part') AND state IN ('blocked','queued','leased')");
  const bool any_ran = any("state IN ('leased','done')");
  const bool tile_ran = any("kind='tile' AND state IN ('leased','done')");
  const std::string next = tile_ran || (!learning_pending && any_ran) ? "rendering" : any_ran ? "learning" : "queued";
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

void JobStore::learning_rounds_in_locked(const std::string& job_id, int frame, const json& request) {
  // Every released part of the frame is done: either learning stops here (the unreleased rounds are
  // dropped) or the next round is released. Decided inside the completion's transaction, so a crash
  // cannot lose it.
  const int64_t f = frame;
  const bool waiting = !db_.query(
                               "SELECT 1 FROM tasks WHERE job_id=? AND frame=? AND kind='learn_part' AND "
                               "state='blocked' LIMIT 1",
                               {job_id, f})
                            .empty();
  bool stop = !waiting;
  if (waiting && learning_stops_) {
    std::vector<std::string> parts;
    for (const auto& p : db_.query("SELECT result FROM tasks WHERE job_id=? AND frame=? AND kind='learn_part' AND "
                                   "state='done' ORDER BY x0",
                                   {job_id, f}))
      parts.push_back(SqliteDb::as_text(p[0]));
    try {
      stop = learning_stops_(request, parts);
    } catch (const std::exception& e) {
      // The merge will name the problem; meanwhile learning goes on as if the rule had asked for more.
      log_error("learning: the stopping rule could not read the parts",
                {{"job", job_id}, {"frame", std::to_string(frame)}, {"error", e.what()}});
    }
  }
  if (stop) {
    if (waiting) {
      db_.query("DELETE FROM tasks WHERE job_id=? AND frame=? AND kind='learn_part' AND state='blocked'", {job_id, f});
      log_info("learning converged",
               {{"job", job_id}, {"frame", std::to_string(frame)}, {"parts_skipped", std::to_string(db_.changes())}});
    }
    db_.query("UPDATE tasks SET state='queued' WHERE job_id=? AND frame=? AND kind='learn' AND state='blocked'",
              {job_id, f});
  } else {
    db_.query(
        "UPDATE tasks SET state='queued' WHERE job_id=? AND frame=? AND kind='learn_part' AND state='blocked' AND y0 = "
        "(SELECT MIN(y0) FROM tasks WHERE job_id=? AND frame=? AND kind='learn_part' AND state='blocked')",
        {job_id, f, job_id, f});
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
  int64_t frame = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto rows = db_.query(
        "SELECT t.state, t.lease_id, t.result, t.kind, t.job_id, t.x0, t.y0, t.x1, t.y1, j.request, j.state, t.frame "
        "FROM tasks t JOIN jobs j ON j.id=t.job_id WHERE t.id=?",
        {task_id});
    if (rows.empty()) return {404, "unknown task " + task_id, "", 0};
    const auto& r = rows[0];
    state = SqliteDb::as_text(r[0]);
    stored = SqliteDb::as_text(r[2]);
    kind = SqliteDb::as_text(r[3]);
    job_id = SqliteDb::as_text(r[4]);
    rect = {int(SqliteDb::as_int(r[5])), int(SqliteDb::as_int(r[6])), int(SqliteDb::as_int(r[7])),
            int(SqliteDb::as_int(r[8]))};
    if (kind == "learn_part") paths = {uint64_t(SqliteDb::as_int(r[5])), uint64_t(SqliteDb::as_int(r[7]))};
    request = json::parse(SqliteDb::as_text(r[9]));
    frame = SqliteDb::as_int(r[11]);
    if (SqliteDb::as_text(r[10]) == "canceled") return {410, "job canceled", "", 0};
    if (state == "done") {
      if (stored == result) return {200, "already done (duplicate ignored)", "", 0};
      log_error("nondeterminism: a finished task was completed with a different result",
                {{"task", task_id}, {"stored", stored}, {"received", result}, {"worker", worker_id}});
      return {409, "task " + task_id + " is already done with a different result", "", 0};
    }
    if (state == "canceled") return {410, "task " + task_id + " was canceled (its frame failed)", "", 0};
    (void)lease_id;  // a late result from an expired lease is still a correct, deterministic result
  }
  // Validation reads files: outside the lock.
  std::string why = validate(kind, request, rect, paths, result);
  if (!why.empty()) return {422, why, "", 0};
  std::lock_guard<std::mutex> lock(mutex_);
  auto again = db_.query("SELECT state, result FROM tasks WHERE id=?", {task_id});
  if (SqliteDb::as_text(again[0][0]) == "done")
    return SqliteDb::as_text(again[0][1]) == result
               ? Completion{200, "already done", "", 0}
               : Completion{409, "task " + task_id + " is already done with a different result", "", 0};
  db_.transaction([&] {
    db_.query("UPDATE tasks SET state='done', result=?, worker_id=?, seconds=?, samples=?, progress=1 WHERE id=?",
              {result, worker_id, seconds, samples, task_id});
    if (kind == "learn_part") {
      if (SqliteDb::as_int(db_.query("SELECT COUNT(*) FROM tasks WHERE job_id=? AND frame=? AND kind='learn_part' "
                                     "AND state NOT IN ('done','blocked')",
                                     {job_id, frame})[0][0]) == 0)
        learning_rounds_in_locked(job_id, int(frame), request);
    } else if (kind == "learn") {
      // Learning's cost is the compute time of its parts and the merge (the parts ran side by side).
      const double learn_seconds =
          seconds + SqliteDb::as_real(db_.query("SELECT COALESCE(SUM(seconds), 0) FROM tasks WHERE job_id=? AND "
                                                "frame=? AND kind='learn_part'",
                                                {job_id, frame})[0][0]);
      // The grid serves this frame and every later frame of the range with the same learning inputs.
      db_.query("UPDATE frames SET grid_digest=? WHERE job_id=? AND learn_frame=?", {result, job_id, frame});
      db_.query("UPDATE frames SET learn_seconds=? WHERE job_id=? AND frame=?", {learn_seconds, job_id, frame});
      auto key = db_.query("SELECT grid_key FROM frames WHERE job_id=? AND frame=?", {job_id, frame});
      db_.query("INSERT OR REPLACE INTO grid_cache(key, digest, learn_seconds) VALUES(?,?,?)",
                {SqliteDb::as_text(key[0][0]), result, learn_seconds});
      db_.query(
          "UPDATE tasks SET state='queued' WHERE job_id=? AND kind='tile' AND state='blocked' AND frame IN "
          "(SELECT frame FROM frames WHERE job_id=? AND learn_frame=? AND state='active')",
          {job_id, job_id, frame});
      if (!request.contains("frames"))
        db_.query("UPDATE jobs SET grid_digest=?, learn_seconds=? WHERE id=?", {result, learn_seconds, job_id});
    } else {
      auto left = db_.query("SELECT COUNT(*) FROM tasks WHERE job_id=? AND frame=? AND kind='tile' AND state!='done'",
                            {job_id, frame});
      if (SqliteDb::as_int(left[0][0]) == 0) {
        db_.query("UPDATE frames SET state='assembling' WHERE job_id=? AND frame=? AND state='active'",
                  {job_id, frame});
        c.job_ready_to_assemble = job_id;
        c.frame = int(frame);
        // The job assembles once no frame renders any more.
        if (db_.query("SELECT 1 FROM frames WHERE job_id=? AND state='active' LIMIT 1", {job_id}).empty())
          db_.query("UPDATE jobs SET state='assembling' WHERE id=?", {job_id});
      }
    }
  });
  refresh_job_state_locked(job_id);
  return c;
}

int JobStore::fail(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                   const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT state, lease_id, job_id, frame FROM tasks WHERE id=?", {task_id});
  if (rows.empty()) return 404;
  if (SqliteDb::as_text(rows[0][0]) != "leased" || SqliteDb::as_text(rows[0][1]) != lease_id) return 409;
  const std::string job_id = SqliteDb::as_text(rows[0][2]);
  db_.query("INSERT INTO task_failures(task_id, job_id, worker_id, message, at) VALUES(?,?,?,?,?)",
            {task_id, job_id, worker_id, message.substr(0, 4000), now_seconds()});
  auto distinct = db_.query("SELECT COUNT(DISTINCT worker_id) FROM task_failures WHERE task_id=?", {task_id});
  log_warn("task failed on a worker", {{"task", task_id}, {"worker", worker_id}, {"message", message}});
  if (SqliteDb::as_int(distinct[0][0]) >= policy_.max_task_failures) {
    db_.query("UPDATE tasks SET state='failed', lease_id=NULL WHERE id=?", {task_id});
    // The task's frame fails (and the frames that wait for its grid); the job's other frames go on.
    fail_frame_locked(job_id, int(SqliteDb::as_int(rows[0][3])),
                      "task " + task_id + " failed on " + std::to_string(policy_.max_task_failures) + " workers");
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
      db_.query("UPDATE frames SET state='failed', error=? WHERE job_id=? AND state IN ('active','assembling')",
                {std::string("no worker left that may run task ") + task_id, job_id});
    }
  }
  return 200;
}

void JobStore::fail_frame_locked(const std::string& job_id, int frame, const std::string& message) {
  db_.query(
      "UPDATE frames SET state='failed', error=? WHERE job_id=? AND (frame=? OR learn_frame=?) AND state='active'",
      {message, job_id, int64_t(frame), int64_t(frame)});
  db_.query(
      "UPDATE tasks SET state='canceled' WHERE job_id=? AND state IN ('blocked','queued','leased') AND frame IN "
      "(SELECT frame FROM frames WHERE job_id=? AND state='failed')",
      {job_id, job_id});
  log_error("frame failed", {{"job", job_id}, {"frame", std::to_string(frame)}, {"message", message}});
  finish_job_if_done_locked(job_id);
}

void JobStore::finish_job_if_done_locked(const std::string& job_id) {
  if (!db_.query("SELECT 1 FROM frames WHERE job_id=? AND state IN ('active','assembling') LIMIT 1", {job_id}).empty())
    return;
  auto failed = db_.query("SELECT frame, error FROM frames WHERE job_id=? AND state='failed' ORDER BY ord", {job_id});
  if (failed.empty()) {
    db_.query("UPDATE jobs SET state='completed', finished=? WHERE id=? AND state NOT IN ('failed','canceled')",
              {now_seconds(), job_id});
    log_info("job completed", {{"job", job_id}});
    return;
  }
  const bool range = json::parse(SqliteDb::as_text(db_.query("SELECT request FROM jobs WHERE id=?", {job_id})[0][0]))
                         .contains("frames");
  std::string error;
  if (!range) {
    error = SqliteDb::as_text(failed[0][1]);
  } else {
    error = std::to_string(failed.size()) + " frame" + (failed.size() == 1 ? "" : "s") + " failed:";
    for (size_t i = 0; i < failed.size() && i < 20; ++i) {
      error += ' ';
      error += std::to_string(SqliteDb::as_int(failed[i][0]));
      if (i + 1 < failed.size()) error += ',';
    }
    if (failed.size() > 20) error += " ...";
    error += " (first: " + SqliteDb::as_text(failed[0][1]) + ")";
  }
  db_.query("UPDATE jobs SET state='failed', finished=?, error=? WHERE id=? AND state NOT IN ('failed','canceled')",
            {now_seconds(), error, job_id});
  log_error("job failed", {{"job", job_id}, {"error", error}});
}

std::vector<TileRecord> JobStore::finished_tiles(const std::string& job_id, int frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<TileRecord> out;
  for (const auto& r :
       db_.query("SELECT x0, y0, x1, y1, result FROM tasks WHERE job_id=? AND frame=? AND kind='tile' AND state='done'",
                 {job_id, int64_t(frame)}))
    out.push_back({{int(SqliteDb::as_int(r[0])), int(SqliteDb::as_int(r[1])), int(SqliteDb::as_int(r[2])),
                    int(SqliteDb::as_int(r[3]))},
                   SqliteDb::as_text(r[4])});
  return out;
}

void JobStore::set_assembled(const std::string& job_id, int frame, const std::string& image_digest) {
  std::lock_guard<std::mutex> lock(mutex_);
  db_.query(
      "UPDATE frames SET state='completed', image_digest=?, finished=? WHERE job_id=? AND frame=? AND "
      "state='assembling'",
      {image_digest, now_seconds(), job_id, int64_t(frame)});
  log_info("frame assembled", {{"job", job_id}, {"frame", std::to_string(frame)}, {"image", image_digest}});
  const bool range = json::parse(SqliteDb::as_text(db_.query("SELECT request FROM jobs WHERE id=?", {job_id})[0][0]))
                         .contains("frames");
  if (!range) db_.query("UPDATE jobs SET image_digest=? WHERE id=?", {image_digest, job_id});
  finish_job_if_done_locked(job_id);
}

void JobStore::set_frame_failed(const std::string& job_id, int frame, const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  db_.query("UPDATE frames SET state='active' WHERE job_id=? AND frame=? AND state='assembling'",
            {job_id, int64_t(frame)});
  fail_frame_locked(job_id, frame, message);
}

void JobStore::set_job_failed(const std::string& job_id, const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  db_.query("UPDATE jobs SET state='failed', finished=?, error=? WHERE id=?", {now_seconds(), message, job_id});
  db_.query("UPDATE tasks SET state='canceled' WHERE job_id=? AND state IN ('blocked','queued','leased')", {job_id});
  db_.query("UPDATE frames SET state='failed', error=? WHERE job_id=? AND state IN ('active','assembling')",
            {message, job_id});
  log_error("job failed", {{"job", job_id}, {"message", message}});
}

std::vector<std::pair<std::string, int>> JobStore::frames_to_assemble() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::pair<std::string, int>> out;
  for (const auto& r :
       db_.query("SELECT f.job_id, f.frame FROM frames f JOIN jobs j ON j.id = f.job_id WHERE f.state='assembling' AND "
                 "j.state NOT IN ('failed','canceled') ORDER BY j.seq, f.ord"))
    out.push_back({SqliteDb::as_text(r[0]), int(SqliteDb::as_int(r[1]))});
  return out;
}

void JobStore::add_counter(const std::string& name, int64_t n) {
  std::lock_guard<std::mutex> lock(mutex_);
  db_.query(
      "INSERT INTO counters(name, value) VALUES(?, ?) ON CONFLICT(name) DO UPDATE SET value = value + excluded.value",
      {name, n});
}

JobStore::RetentionResult JobStore::delete_jobs_ended_before(double before) {
  std::lock_guard<std::mutex> lock(mutex_);
  RetentionResult out;
  for (const auto& r :
       db_.query("SELECT id FROM jobs WHERE state IN ('completed','failed','canceled') AND finished < ? "
                 "ORDER BY seq",
                 {before}))
    out.deleted_jobs.push_back(SqliteDb::as_text(r[0]));
  db_.transaction([&] {
    for (const auto& id : out.deleted_jobs) delete_job_rows_locked(id);
    auto add = [&](const SqlValue& v) {
      if (!SqliteDb::is_null(v) && !SqliteDb::as_text(v).empty()) out.referenced.insert(SqliteDb::as_text(v));
    };
    for (const auto& r : db_.query("SELECT request, grid_digest, image_digest FROM jobs")) {
      const json req = json::parse(SqliteDb::as_text(r[0]), nullptr, false);
      if (req.is_object()) {
        if (req.contains("env") && req["env"].is_string()) out.referenced.insert(req["env"].get<std::string>());
        if (req.contains("scene") && req["scene"].contains("files"))
          for (const auto& [path, digest] : req["scene"]["files"].items())
            if (digest.is_string()) out.referenced.insert(digest.get<std::string>());
      }
      add(r[1]);
      add(r[2]);
    }
    for (const auto& r : db_.query("SELECT result FROM tasks WHERE result IS NOT NULL")) add(r[0]);
    for (const auto& r : db_.query("SELECT grid_digest, image_digest FROM frames")) {
      add(r[0]);
      add(r[1]);
    }
    // A cached grid lives as long as a job uses it (the cache is for jobs submitted again while their
    // predecessors are kept).
    for (const auto& r : db_.query("SELECT key, digest FROM grid_cache"))
      if (!out.referenced.count(SqliteDb::as_text(r[1]))) db_.query("DELETE FROM grid_cache WHERE key=?", {r[0]});
  });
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

void JobStore::delete_job_rows_locked(const std::string& job_id) {
  for (const char* table : {"tasks", "frames", "task_failures"})
    db_.query(std::string("DELETE FROM ") + table + " WHERE job_id=?", {job_id});
  db_.query("DELETE FROM jobs WHERE id=?", {job_id});
}

int JobStore::set_paused(const std::string& job_id, bool paused) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT state FROM jobs WHERE id=?", {job_id});
  if (rows.empty()) return 404;
  const std::string state = SqliteDb::as_text(rows[0][0]);
  if (job_ended(state)) return 409;
  db_.query("UPDATE jobs SET paused=? WHERE id=?", {int64_t(paused), job_id});
  log_info(paused ? "job paused" : "job resumed", {{"job", job_id}});
  return 200;
}

int JobStore::requeue_failed(const std::string& job_id, int64_t* applied) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT state, request FROM jobs WHERE id=?", {job_id});
  if (rows.empty()) return 404;
  if (SqliteDb::as_text(rows[0][0]) == "canceled") return 409;
  const json request = json::parse(SqliteDb::as_text(rows[0][1]));
  *applied = 0;
  db_.transaction([&] {
    const auto frames =
        db_.query("SELECT frame, learn_frame, grid_digest FROM frames WHERE job_id=? AND state='failed'", {job_id});
    // Failures of the tasks put back are forgotten, so every worker may take them again.
    auto requeue = [&](const SqlValue& frame, const char* kinds, const std::string& to) {
      db_.query(std::string("DELETE FROM task_failures WHERE task_id IN (SELECT id FROM tasks WHERE job_id=? AND "
                            "frame=? AND kind IN ") +
                    kinds + " AND state IN ('failed','canceled'))",
                {job_id, frame});
      db_.query(std::string("UPDATE tasks SET state=?, lease_id=NULL, worker_id=NULL, progress=0 WHERE job_id=? AND "
                            "frame=? AND kind IN ") +
                    kinds + " AND state IN ('failed','canceled')",
                {to, job_id, frame});
      *applied += db_.changes();
    };
    std::set<int64_t> relearn;  // frames whose learning failed (or was canceled with the job)
    for (const auto& f : frames) {
      // A frame renders at once when it has its grid or needs none (no prepass); else its tiles wait
      // for the grid of the frame that learns it, whose learning is put back below.
      const bool has_grid = !SqliteDb::is_null(f[2]) || SqliteDb::is_null(f[1]);
      requeue(f[0], "('tile')", has_grid ? "queued" : "blocked");
      if (!has_grid) relearn.insert(SqliteDb::as_int(f[1]));
      db_.query("UPDATE frames SET state='active', error=NULL WHERE job_id=? AND frame=?", {job_id, f[0]});
    }
    const bool may_stop = learning_may_stop_early(job_request_from_json(request).frame.learn_settings());
    for (const int64_t g : relearn) {
      // A learning part goes back to the state it had: queued if its round had been released (a part of
      // it was done or failed, or the round is never held back), blocked otherwise. The stopping rule
      // then decides again, from the same finished rounds, what it decided before.
      const SqlValue frame = g;
      if (may_stop)
        db_.query(
            "UPDATE tasks SET state='blocked', lease_id=NULL, worker_id=NULL WHERE job_id=? AND frame=? AND "
            "kind='learn_part' AND state='canceled' AND y0 >= ? AND NOT EXISTS (SELECT 1 FROM tasks o WHERE "
            "o.job_id=tasks.job_id AND o.frame=tasks.frame AND o.kind='learn_part' AND o.y0=tasks.y0 AND o.state IN "
            "('done','failed'))",
            {job_id, frame, int64_t(kLearnMinRounds)});
      *applied += db_.changes();
      requeue(frame, "('learn_part')", "queued");
      requeue(frame, "('learn')", "blocked");  // the merge waits for the parts
      // Nothing of the frame's learning left to run: release the next round or the merge, as complete() would.
      if (SqliteDb::as_int(db_.query("SELECT COUNT(*) FROM tasks WHERE job_id=? AND frame=? AND kind='learn_part' "
                                     "AND state NOT IN ('done','blocked')",
                                     {job_id, frame})[0][0]) == 0)
        learning_rounds_in_locked(job_id, int(g), request);
    }
    if (!frames.empty()) {
      db_.query("UPDATE jobs SET state='queued', finished=NULL, error=NULL WHERE id=?", {job_id});
      refresh_job_state_locked(job_id);
    }
  });
  log_info("failed tasks requeued", {{"job", job_id}, {"tasks", std::to_string(*applied)}});
  return 200;
}

int JobStore::delete_job(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query("SELECT state FROM jobs WHERE id=?", {job_id});
  if (rows.empty()) return 404;
  const std::string state = SqliteDb::as_text(rows[0][0]);
  if (!job_ended(state)) return 409;
  db_.transaction([&] { delete_job_rows_locked(job_id); });
  log_info("job deleted", {{"job", job_id}});
  return 200;
}

int JobStore::remove_worker(const std::string& worker_id, int64_t* applied) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (db_.query("SELECT 1 FROM workers WHERE id=?", {worker_id}).empty()) return 404;
  db_.query("UPDATE tasks SET state='queued', lease_id=NULL, worker_id=NULL WHERE worker_id=? AND state='leased'",
            {worker_id});
  *applied = db_.changes();
  db_.query("DELETE FROM workers WHERE id=?", {worker_id});
  log_info("worker removed", {{"worker", worker_id}, {"tasks_requeued", std::to_string(*applied)}});
  return 200;
}

json JobStore::workers_json() {
  std::lock_guard<std::mutex> lock(mutex_);
  json list = json::array();
  for (const auto& r : db_.query(
           "SELECT w.id, w.name, w.threads, w.registered, w.last_seen, w.draining, w.version, "
           "(SELECT t.id FROM tasks t WHERE t.worker_id=w.id AND t.state='leased' LIMIT 1), "
           "(SELECT COUNT(*) FROM tasks t WHERE t.worker_id=w.id AND t.state='done'), "
           "(SELECT COUNT(*) FROM task_failures f WHERE f.worker_id=w.id) FROM workers w ORDER BY w.registered")) {
    list.push_back({{"id", SqliteDb::as_text(r[0])},
                    {"name", SqliteDb::as_text(r[1])},
                    {"threads", SqliteDb::as_int(r[2])},
                    {"registered_at", rfc3339(SqliteDb::as_real(r[3]))},
                    {"last_seen_at", rfc3339(SqliteDb::as_real(r[4]))},
                    {"seconds_since_seen", std::max(0.0, now_seconds() - SqliteDb::as_real(r[4]))},
                    {"draining", SqliteDb::as_int(r[5]) != 0},
                    {"version", SqliteDb::is_null(r[6]) ? json(nullptr) : json(SqliteDb::as_text(r[6]))},
                    {"current_task", SqliteDb::is_null(r[7]) ? json(nullptr) : json(SqliteDb::as_text(r[7]))},
                    {"tasks_done", SqliteDb::as_int(r[8])},
                    {"tasks_failed", SqliteDb::as_int(r[9])}});
  }
  return {{"workers", list}};
}

std::optional<json> JobStore::tasks_json(const std::string& job_id, std::optional<int> frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (db_.query("SELECT 1 FROM jobs WHERE id=?", {job_id}).empty()) return std::nullopt;
  if (!frame) {
    auto first = db_.query("SELECT frame FROM frames WHERE job_id=? ORDER BY ord LIMIT 1", {job_id});
    frame = first.empty() ? 0 : int(SqliteDb::as_int(first[0][0]));
  }
  // Who failed each task and why (the tile view's failed-by list), in the order it happened.
  std::map<std::string, json> failures;
  for (const auto& f : db_.query("SELECT f.task_id, f.worker_id, f.message, f.at FROM task_failures f JOIN tasks t ON "
                                 "t.id=f.task_id WHERE t.job_id=? AND t.frame=? ORDER BY f.at",
                                 {job_id, int64_t(*frame)}))
    failures[SqliteDb::as_text(f[0])].push_back({{"worker_id", SqliteDb::as_text(f[1])},
                                                 {"message", SqliteDb::as_text(f[2])},
                                                 {"at", rfc3339(SqliteDb::as_real(f[3]))}});
  const double now = now_seconds();
  json list = json::array();
  for (const auto& r :
       db_.query("SELECT t.id, t.kind, t.state, t.x0, t.y0, t.x1, t.y1, t.worker_id, t.seconds, t.progress, "
                 "(SELECT COUNT(*) FROM task_failures f WHERE f.task_id=t.id), t.lease_expires FROM tasks t WHERE "
                 "t.job_id=? AND t.frame=? ORDER BY t.ord",
                 {job_id, int64_t(*frame)})) {
    json t = {{"id", SqliteDb::as_text(r[0])},
              {"kind", SqliteDb::as_text(r[1])},
              {"state", SqliteDb::as_text(r[2])},
              {"worker_id", SqliteDb::is_null(r[7]) ? json(nullptr) : json(SqliteDb::as_text(r[7]))},
              {"seconds", SqliteDb::as_real(r[8])},
              {"progress", SqliteDb::as_real(r[9])},
              {"attempts", SqliteDb::as_int(r[10])}};
    if (auto it = failures.find(SqliteDb::as_text(r[0])); it != failures.end()) t["failures"] = it->second;
    // A lease is renewed by each heartbeat to lease_seconds ahead: how long ago the worker last spoke.
    if (t["state"] == "leased" && !SqliteDb::is_null(r[11]))
      t["seconds_since_heartbeat"] = std::max(0.0, now - (SqliteDb::as_real(r[11]) - policy_.lease_seconds));
    if (t["kind"] == "tile")
      t["rect"] = {{"x0", SqliteDb::as_int(r[3])},
                   {"y0", SqliteDb::as_int(r[4])},
                   {"x1", SqliteDb::as_int(r[5])},
                   {"y1", SqliteDb::as_int(r[6])}};
    list.push_back(t);
  }
  return json{{"job_id", job_id}, {"frame", *frame}, {"tasks", list}};
}

}  // namespace envgrid

#include "server/job_store.h"

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cmath>
#include <ctime>
#include <map>
#include <set>

#include "common/lightgrid/learning.h"
#include "common/render/renderer.h"
#include "common/util/log.h"
#include "server/farm_transitions.h"

namespace envgrid {

using json = nlohmann::json;

namespace {
const std::string kDone = sql(TaskState::done);

SqlValue text_or_null(const std::string& s) { return s.empty() ? SqlValue(nullptr) : SqlValue(s); }
}  // namespace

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

PixelRect JobStore::TaskRow::rect() const { return {int(x0), int(y0), int(x1), int(y1)}; }
PathRange JobStore::TaskRow::paths() const {
  return kind == TaskKind::learn_part ? PathRange{uint64_t(x0), uint64_t(x1)} : PathRange{};
}

std::optional<JobStore::TaskRow> JobStore::task_row_locked(const std::string& task_id) {
  auto rows = db_.query(
      "SELECT t.id, t.state, t.kind, t.job_id, t.frame, t.lease_id, t.worker_id, t.result, t.x0, t.y0, t.x1, t.y1, "
      "j.state, j.request FROM tasks t JOIN jobs j ON j.id=t.job_id WHERE t.id=?",
      {task_id});
  if (rows.empty()) return std::nullopt;
  const SqlRow& r = rows[0];
  TaskRow t;
  t.id = SqliteDb::as_text(r[0]);
  t.state = task_state_from_text(SqliteDb::as_text(r[1]));
  t.kind = task_kind_from_text(SqliteDb::as_text(r[2]));
  t.job_id = SqliteDb::as_text(r[3]);
  t.frame = SqliteDb::as_int(r[4]);
  t.lease_id = SqliteDb::as_text(r[5]);
  t.worker_id = SqliteDb::as_text(r[6]);
  t.result = SqliteDb::as_text(r[7]);
  t.x0 = SqliteDb::as_int(r[8]);
  t.y0 = SqliteDb::as_int(r[9]);
  t.x1 = SqliteDb::as_int(r[10]);
  t.y1 = SqliteDb::as_int(r[11]);
  t.job_state = job_state_from_text(SqliteDb::as_text(r[12]));
  t.request = json::parse(SqliteDb::as_text(r[13]));
  return t;
}

// A row of lease()'s query: t.id, t.kind, t.job_id, t.x0, t.y0, t.x1, t.y1, j.request, fr.grid_digest,
// t.lease_id, t.frame.
LeasedTask JobStore::leased_task_from_row(const SqlRow& r) {
  LeasedTask t;
  t.task_id = SqliteDb::as_text(r[0]);
  t.kind = task_kind_from_text(SqliteDb::as_text(r[1]));
  t.job_id = SqliteDb::as_text(r[2]);
  t.rect = {int(SqliteDb::as_int(r[3])), int(SqliteDb::as_int(r[4])), int(SqliteDb::as_int(r[5])),
            int(SqliteDb::as_int(r[6]))};
  t.job = json::parse(SqliteDb::as_text(r[7]));
  t.grid_digest = SqliteDb::as_text(r[8]);
  t.lease_id = SqliteDb::is_null(r[9]) ? "lease-" + random_hex(8) : SqliteDb::as_text(r[9]);
  t.frame = int(SqliteDb::as_int(r[10]));
  if (t.kind == TaskKind::learn_part) t.paths = {uint64_t(SqliteDb::as_int(r[3])), uint64_t(SqliteDb::as_int(r[5]))};
  return t;
}

std::optional<JobState> JobStore::job_state_locked(const std::string& job_id) {
  auto rows = db_.query("SELECT state FROM jobs WHERE id=?", {job_id});
  if (rows.empty()) return std::nullopt;
  return job_state_from_text(SqliteDb::as_text(rows[0][0]));
}

bool JobStore::job_is_range_locked(const std::string& job_id) {
  return json::parse(SqliteDb::as_text(db_.scalar("SELECT request FROM jobs WHERE id=?", {job_id}))).contains("frames");
}

void JobStore::add_counter_locked(const std::string& name, int64_t n) {
  db_.query(
      "INSERT INTO counters(name, value) VALUES(?, ?) ON CONFLICT(name) DO UPDATE SET value = value + excluded.value",
      {name, n});
}

void create_farm_schema(SqliteDb& db) {
  db.exec(R"(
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
    for (const auto& r : db.query(std::string("PRAGMA table_info(") + table + ")"))
      if (SqliteDb::as_text(r[1]) == column) return true;
    return false;
  };
  if (!has_column("workers", "draining")) db.exec("ALTER TABLE workers ADD COLUMN draining INTEGER DEFAULT 0");
  if (!has_column("tasks", "frame")) db.exec("ALTER TABLE tasks ADD COLUMN frame INTEGER DEFAULT 0");
  if (!has_column("jobs", "paused")) db.exec("ALTER TABLE jobs ADD COLUMN paused INTEGER DEFAULT 0");
  if (!has_column("workers", "version")) db.exec("ALTER TABLE workers ADD COLUMN version TEXT");
  // Frames (issue 12): a job renders one or more; each has its grid (learned by itself, by an earlier
  // frame with the same learning inputs: learn_frame, or from the cache) and its assembled image.
  // State: active -> assembling -> completed; active -> failed | canceled.
  db.exec(R"(
    CREATE TABLE IF NOT EXISTS frames(job_id TEXT NOT NULL, frame INTEGER NOT NULL, ord INTEGER, learn_frame INTEGER,
      grid_key TEXT, grid_digest TEXT, cache_hit INTEGER DEFAULT 0, learn_seconds REAL, image_digest TEXT,
      state TEXT NOT NULL, error TEXT, finished REAL, PRIMARY KEY(job_id, frame));
    CREATE INDEX IF NOT EXISTS tasks_by_frame ON tasks(job_id, frame, kind, state);
    CREATE INDEX IF NOT EXISTS tasks_by_job_order ON tasks(job_id, state, ord);
    CREATE INDEX IF NOT EXISTS tasks_by_job_kind ON tasks(job_id, kind, state);
    CREATE INDEX IF NOT EXISTS task_failures_by_task ON task_failures(task_id, worker_id);
  )");
  if (!has_column("frames", "estimated_rel_mse")) db.exec("ALTER TABLE frames ADD COLUMN estimated_rel_mse REAL");
  // A tile's finish time and its summed per-pixel error estimate: the estimate series of its frame.
  if (!has_column("tasks", "finished")) db.exec("ALTER TABLE tasks ADD COLUMN finished REAL");
  if (!has_column("tasks", "luminance_sum")) db.exec("ALTER TABLE tasks ADD COLUMN luminance_sum REAL");
  if (!has_column("tasks", "error_sums")) db.exec("ALTER TABLE tasks ADD COLUMN error_sums TEXT");
  // The learning parts (their result digests, in path order, a JSON array) whose paths' radiance the
  // frame's image counts (prepass_samples = counted): the frame's own, its learn_frame's, or those the
  // grid cache keeps with its grid.
  if (!has_column("frames", "prepass_parts")) db.exec("ALTER TABLE frames ADD COLUMN prepass_parts TEXT");
  if (!has_column("grid_cache", "prepass_parts")) db.exec("ALTER TABLE grid_cache ADD COLUMN prepass_parts TEXT");
  // A state folder from before frames: each job is one frame, numbered 0.
  db.exec(R"(
    INSERT INTO frames(job_id, frame, ord, learn_frame, grid_key, grid_digest, cache_hit, learn_seconds, image_digest,
      state)
    SELECT id, 0, 0, CASE WHEN cache_hit = 0 THEN 0 END, grid_key, grid_digest, cache_hit, learn_seconds, image_digest,
      CASE WHEN state IN ('completed', 'assembling', 'failed', 'canceled') THEN state ELSE 'active' END
    FROM jobs WHERE NOT EXISTS (SELECT 1 FROM frames f WHERE f.job_id = jobs.id);
  )");
}

JobStore::JobStore(const std::string& db_path, LeasePolicy policy) : db_(db_path), policy_(policy) {
  create_farm_schema(db_);
}

namespace {
// Learning is split into parts that any workers learn at once (x0, x1 = the part's path range), then
// one merge task adds them up and builds the blob: integer sums, so the same bits for any split.
// Parts never straddle a learning round (rounds are what the stopping rule adds up, in order);
// `learn_parts` counts a frame's parts, spread over the rounds, at least one each.
std::vector<std::pair<uint64_t, uint64_t>> learning_part_ranges(uint64_t paths, int learn_parts) {
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  const int rounds = learn_round_count(paths);
  const uint64_t per_round = uint64_t((std::max(1, learn_parts) + rounds - 1) / rounds);
  for (int round = 0; round < rounds; ++round) {
    const uint64_t begin = learn_round_begin(paths, round), end = learn_round_begin(paths, round + 1);
    const uint64_t parts = std::clamp<uint64_t>(per_round, 1, end - begin);
    for (uint64_t k = 0; k < parts; ++k)
      ranges.push_back({begin + k * (end - begin) / parts, begin + (k + 1) * (end - begin) / parts});
  }
  return ranges;
}
}  // namespace

std::string JobStore::create_job(const JobRequest& r, const std::vector<std::string>& grid_keys) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::vector<int> frames = r.frame_numbers();
  if (grid_keys.size() != frames.size()) throw std::logic_error("create_job: one grid key per frame");
  NewJob job;
  job.id = "job-" + random_hex(8);
  job.request = &r;
  // The prepass (learning, and the light cache) runs for the adaptive sampler or gi = lightcache.
  job.prepass = r.frame.sampler == "adaptive" || r.frame.gi != "brute";
  job.buckets = split_into_buckets(r.frame.width, r.frame.height, r.frame.bucket);
  job.paths = std::max<uint64_t>(1, r.frame.learn_paths);
  job.ranges = learning_part_ranges(job.paths, policy_.learn_parts);
  // With gi = brute learning may stop early: rounds from kLearnMinRounds on wait ('blocked', y0 = the
  // round) until the rounds before them are in and the stopping rule asks for more (complete()).
  job.may_stop = learning_may_stop_early(r.frame.learn_settings());
  db_.transaction([&] {
    int64_t seq = SqliteDb::as_int(db_.scalar("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs"));
    db_.query(
        "INSERT INTO jobs(id, seq, state, request, priority, grid_key, cache_hit, created) VALUES(?,?,?,?,?,?,?,?)",
        {job.id, seq, std::string(to_text(JobState::queued)), to_json(r).dump(), int64_t(r.priority), grid_keys[0],
         int64_t(0), now_seconds()});
    for (size_t fi = 0; fi < frames.size(); ++fi) insert_frame_locked(job, fi, frames[fi], grid_keys[fi]);
    if (!r.frames && job.cache_hits > 0) {
      auto f = db_.query("SELECT grid_digest, learn_seconds FROM frames WHERE job_id=?", {job.id});
      db_.query("UPDATE jobs SET grid_digest=?, learn_seconds=?, cache_hit=1 WHERE id=?", {f[0][0], f[0][1], job.id});
    }
    if (job.cache_hits > 0) add_counter_locked("grid_cache_hits", job.cache_hits);
    if (job.reused > 0) add_counter_locked("grids_reused_between_frames", job.reused);
  });
  log_info("job created", {{"job", job.id},
                           {"frames", std::to_string(frames.size())},
                           {"grids_to_learn", std::to_string(job.learned)},
                           {"grids_reused", std::to_string(job.reused)},
                           {"grid_cache_hits", std::to_string(job.cache_hits)}});
  return job.id;
}

// Frame `fi` of the job (number `frame`): its row and its tasks. Its grid comes from the cache, from an
// earlier frame of the range with the same key, or is learned here.
void JobStore::insert_frame_locked(NewJob& job, size_t fi, int frame, const std::string& key) {
  std::string cached;
  double cached_learn = 0;
  SqlValue learn_frame = nullptr, prepass_parts = nullptr;
  bool learns_here = false;
  if (job.prepass) {
    auto rows = db_.query("SELECT digest, learn_seconds, prepass_parts FROM grid_cache WHERE key=?", {key});
    if (!rows.empty()) {
      cached = SqliteDb::as_text(rows[0][0]);
      cached_learn = SqliteDb::as_real(rows[0][1]);
      prepass_parts = rows[0][2];
      ++job.cache_hits;
    } else if (auto it = job.learned_by.find(key); it != job.learned_by.end()) {
      learn_frame = int64_t(it->second);  // an earlier frame of this range learns the same inputs
      ++job.reused;
    } else {
      job.learned_by[key] = frame;
      learn_frame = int64_t(frame);
      learns_here = true;
      ++job.learned;
    }
  }
  db_.query(
      "INSERT INTO frames(job_id, frame, ord, learn_frame, grid_key, grid_digest, cache_hit, learn_seconds, state, "
      "prepass_parts) VALUES(?,?,?,?,?,?,?,?,?,?)",
      {job.id, int64_t(frame), int64_t(fi), learn_frame, key, text_or_null(cached), int64_t(!cached.empty()),
       cached.empty() ? SqlValue(nullptr) : SqlValue(cached_learn), std::string(to_text(FrameState::active)),
       prepass_parts});
  // Tasks are leased in `ord` order: frame by frame, each frame's learning before its tiles (a worker
  // with nothing of frame k left to do learns frame k + 1 meanwhile). Task ids of a still job are as
  // they always were; a range's carry the frame.
  const std::string prefix = job.request->frames ? job.id + "-f" + std::to_string(frame) : job.id;
  const int64_t stride = int64_t(job.ranges.size() + 1 + job.buckets.size()), base = int64_t(fi) * stride;
  if (learns_here) {
    for (size_t k = 0; k < job.ranges.size(); ++k) {
      const int round = int(job.ranges[k].first / learn_round_paths(job.paths));
      const TaskState state = job.may_stop && round >= kLearnMinRounds ? TaskState::blocked : TaskState::queued;
      db_.query("INSERT INTO tasks(id, job_id, frame, kind, ord, x0, y0, x1, state) VALUES(?,?,?,?,?,?,?,?,?)",
                {prefix + "-learn-part-" + std::to_string(k), job.id, int64_t(frame),
                 std::string(to_text(TaskKind::learn_part)), base + int64_t(k), int64_t(job.ranges[k].first),
                 int64_t(round), int64_t(job.ranges[k].second), std::string(to_text(state))});
    }
    db_.query("INSERT INTO tasks(id, job_id, frame, kind, ord, state) VALUES(?,?,?,?,?,?)",
              {prefix + "-learn", job.id, int64_t(frame), std::string(to_text(TaskKind::learn)),
               base + int64_t(job.ranges.size()), std::string(to_text(TaskState::blocked))});
  }
  const TaskState tile_state = job.prepass && cached.empty() ? TaskState::blocked : TaskState::queued;
  for (size_t i = 0; i < job.buckets.size(); ++i) {
    const auto& b = job.buckets[i];
    db_.query("INSERT INTO tasks(id, job_id, frame, kind, ord, x0, y0, x1, y1, state) VALUES(?,?,?,?,?,?,?,?,?,?)",
              {prefix + "-tile-" + std::to_string(i), job.id, int64_t(frame), std::string(to_text(TaskKind::tile)),
               base + int64_t(job.ranges.size() + 1 + i), int64_t(b.x0), int64_t(b.y0), int64_t(b.x1), int64_t(b.y1),
               std::string(to_text(tile_state))});
  }
}

namespace {
json text_or_json_null(const SqlValue& v) { return SqliteDb::is_null(v) ? json(nullptr) : json(SqliteDb::as_text(v)); }
json real_or_json_null(const SqlValue& v) { return SqliteDb::is_null(v) ? json(nullptr) : json(SqliteDb::as_real(v)); }
json time_or_json_null(const SqlValue& v) {
  return SqliteDb::is_null(v) ? json(nullptr) : json(rfc3339(SqliteDb::as_real(v)));
}
}  // namespace

std::optional<json> JobStore::job_json(const std::string& id, bool with_frames) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto rows = db_.query(
      "SELECT id, state, request, grid_digest, cache_hit, learn_seconds, image_digest, created, started, "
      "finished, error, paused FROM jobs WHERE id=?",
      {id});
  if (rows.empty()) return std::nullopt;
  const auto& r = rows[0];
  const SqlValue &started = r[8], &finished = r[9], &error = r[10];
  json j;
  j["id"] = SqliteDb::as_text(r[0]);
  j["state"] = SqliteDb::as_text(r[1]);
  j["paused"] = SqliteDb::as_int(r[11]) != 0;
  j["request"] = json::parse(SqliteDb::as_text(r[2]));
  j["grid"] = {{"digest", text_or_json_null(r[3])}, {"cache_hit", SqliteDb::as_int(r[4]) != 0}};
  j["learn_seconds"] = real_or_json_null(r[5]);
  j["image_digest"] = text_or_json_null(r[6]);
  j["created_at"] = rfc3339(SqliteDb::as_real(r[7]));
  j["started_at"] = time_or_json_null(started);
  j["finished_at"] = time_or_json_null(finished);
  job_progress_json_locked(id, SqliteDb::as_real(started),
                           SqliteDb::is_null(finished) ? 0 : SqliteDb::as_real(finished), j);
  job_frames_json_locked(id, with_frames, j);
  json workers = json::array();
  for (const auto& w : db_.query(
           "SELECT DISTINCT worker_id FROM tasks WHERE job_id=? AND state=" + kDone + " AND worker_id IS NOT NULL",
           {id}))
    workers.push_back(SqliteDb::as_text(w[0]));
  j["workers"] = workers;
  json errors = json::array();
  for (const auto& e :
       db_.query("SELECT task_id, worker_id, message FROM task_failures WHERE job_id=? ORDER BY at", {id}))
    errors.push_back(
        {{"task", SqliteDb::as_text(e[0])}, {"worker", SqliteDb::as_text(e[1])}, {"message", SqliteDb::as_text(e[2])}});
  if (!SqliteDb::is_null(error))
    errors.push_back({{"task", ""}, {"worker", ""}, {"message", SqliteDb::as_text(error)}});
  j["errors"] = errors;
  return j;
}

// The job's tiles and learning parts: counts, rate and the time left (finished 0: still running).
void JobStore::job_progress_json_locked(const std::string& id, double started, double finished, json& j) {
  auto tiles = db_.query(
      "SELECT COUNT(*), SUM(state=" + kDone + "), COALESCE(SUM(CASE WHEN state=" + kDone +
          " THEN samples END), 0), SUM(state=" + sql(TaskState::leased) + "), SUM(state=" + sql(TaskState::failed) +
          "), COALESCE(SUM((x1 - x0) * (y1 - y0)), 0), COALESCE(SUM(CASE WHEN state=" + kDone +
          " THEN (x1 - x0) * (y1 - y0) END), 0) FROM tasks WHERE job_id=? AND kind=" + sql(TaskKind::tile),
      {id});
  int64_t total = SqliteDb::as_int(tiles[0][0]), done = SqliteDb::as_int(tiles[0][1]);
  double samples = SqliteDb::as_real(tiles[0][2]);
  j["tiles_total"] = total;
  j["tiles_done"] = done;
  // Progress in pixels: a pixel has converged once its tile is in (its count was set from its
  // neighbours' pilots, and it took them all).
  j["pixels_total"] = SqliteDb::as_int(tiles[0][5]);
  j["pixels_converged"] = SqliteDb::as_int(tiles[0][6]);
  // The dashboard's stacked bar: done / running / failed, the rest waiting (queued, or blocked on learning).
  j["tiles_running"] = SqliteDb::as_int(tiles[0][3]);
  j["tiles_failed"] = SqliteDb::as_int(tiles[0][4]);
  // Learning's progress: its parts (finished, and the fractions that running parts reported).
  auto learn =
      db_.query("SELECT COUNT(*), SUM(state=" + kDone + "), COALESCE(SUM(CASE WHEN state=" + kDone +
                    " THEN 1 ELSE progress END), 0) FROM tasks WHERE job_id=? AND kind=" + sql(TaskKind::learn_part),
                {id});
  const int64_t parts = SqliteDb::as_int(learn[0][0]);
  j["learn_parts_total"] = parts;
  j["learn_parts_done"] = SqliteDb::as_int(learn[0][1]);
  j["learn_progress"] = parts > 0 ? json(SqliteDb::as_real(learn[0][2]) / double(parts)) : json(nullptr);
  double end = finished == 0 ? now_seconds() : finished;
  double wall = started > 0 ? std::max(1e-3, end - started) : 0;
  j["samples_per_second"] = wall > 0 ? samples / wall : 0.0;
  j["eta_seconds"] =
      (done > 0 && done < total && wall > 0) ? json(wall * double(total - done) / double(done)) : json(nullptr);
}

// Per frame, its estimate as tiles finished: after each (at most kSeriesPoints, evenly by tile, and the
// last), the seconds since the job started, the pixels converged (every pixel of a finished tile has
// taken its samples) and the estimated relMSE of the frame as it stands, a pixel not rendered yet
// counting 1 (the relative error of the black it shows); a tile without a recorded error ends the series.
// `pixels`: each frame's pixel count.
std::map<int64_t, json> JobStore::estimate_series_locked(const std::string& id,
                                                         const std::map<int64_t, int64_t>& pixels) {
  constexpr size_t kSeriesPoints = 48;
  const double started = SqliteDb::as_real(db_.scalar("SELECT COALESCE(started, 0) FROM jobs WHERE id=?", {id}));
  struct Finished {
    double at, pixels, luminance;
    std::vector<double> error_sums;
  };
  std::map<int64_t, std::vector<Finished>> tiles;
  std::map<int64_t, bool> broken;
  for (const auto& t :
       db_.query("SELECT frame, finished, (x1 - x0) * (y1 - y0), luminance_sum, error_sums FROM tasks WHERE job_id=? "
                 "AND kind=" +
                     sql(TaskKind::tile) + " AND state=" + kDone + " ORDER BY frame, finished, ord",
                 {id})) {
    const int64_t frame = SqliteDb::as_int(t[0]);
    if (broken[frame] || SqliteDb::is_null(t[1]) || SqliteDb::is_null(t[3]) || SqliteDb::is_null(t[4])) {
      broken[frame] = true;
      continue;
    }
    tiles[frame].push_back({SqliteDb::as_real(t[1]), double(SqliteDb::as_int(t[2])), SqliteDb::as_real(t[3]),
                            json::parse(SqliteDb::as_text(t[4])).get<std::vector<double>>()});
  }
  std::map<int64_t, json> out;
  for (const auto& [frame, p] : tiles) {
    const auto total = pixels.find(frame);
    const double n = double(std::max<int64_t>(1, total == pixels.end() ? 0 : total->second));
    json s = json::array();
    const size_t step = (p.size() + kSeriesPoints - 1) / kSeriesPoints;
    double done = 0, luminance = 0;
    for (size_t k = 0; k < p.size(); ++k) {
      done += p[k].pixels;
      luminance += p[k].luminance;
      if (k % step != 0 && k + 1 != p.size()) continue;
      // Every finished tile scored at the frame's mean luminance so far.
      double error = 0;
      for (size_t i = 0; i <= k; ++i) error += tile_error_at(p[i].error_sums, luminance / done);
      s.push_back({{"seconds", started > 0 ? std::max(0.0, p[k].at - started) : 0.0},
                   {"pixels_converged", int64_t(done)},
                   {"estimated_rel_mse", (error + (n - done)) / n}});
    }
    out[frame] = std::move(s);
  }
  return out;
}

// Frames: each one's state, tiles, grid (learned by itself, reused from an earlier frame of the range
// with equal learning inputs, or a cache hit) and image; and their counts.
void JobStore::job_frames_json_locked(const std::string& id, bool with_frames, json& j) {
  struct FrameTiles {
    int64_t done = 0, total = 0, pixels = 0, pixels_done = 0;
    double seconds = 0;
  };
  std::map<int64_t, FrameTiles> frame_tiles;
  for (const auto& t :
       db_.query("SELECT frame, SUM(state=" + kDone + "), COUNT(*), COALESCE(SUM(CASE WHEN state=" + kDone +
                     " THEN seconds END), 0), SUM((x1 - x0) * (y1 - y0)), COALESCE(SUM(CASE WHEN state=" + kDone +
                     " THEN (x1 - x0) * (y1 - y0) END), 0) FROM tasks WHERE job_id=? AND kind=" + sql(TaskKind::tile) +
                     " GROUP BY frame",
                 {id}))
    frame_tiles[SqliteDb::as_int(t[0])] = {SqliteDb::as_int(t[1]), SqliteDb::as_int(t[2]), SqliteDb::as_int(t[4]),
                                           SqliteDb::as_int(t[5]), SqliteDb::as_real(t[3])};
  // The series parses every finished tile's error sums: only for the job's own page, not its list row.
  std::map<int64_t, json> series;
  if (with_frames) {
    std::map<int64_t, int64_t> pixels;
    for (const auto& [frame, tiles] : frame_tiles) pixels[frame] = tiles.pixels;
    series = estimate_series_locked(id, pixels);
  }
  json frames = json::array();
  int64_t frames_total = 0, frames_done = 0, frames_failed = 0, grids_learned = 0, grids_reused = 0, grids_cached = 0;
  double learn_total = 0, estimate_sum = 0;
  int64_t estimates = 0;
  for (const auto& f :
       db_.query("SELECT frame, state, learn_frame, grid_digest, cache_hit, learn_seconds, "
                 "image_digest, error, finished, estimated_rel_mse FROM frames WHERE job_id=? ORDER BY ord",
                 {id})) {
    const int64_t number = SqliteDb::as_int(f[0]);
    const FrameState state = frame_state_from_text(SqliteDb::as_text(f[1]));
    const SqlValue &learn_frame = f[2], &learn_seconds = f[5], &finished = f[8];
    const bool cache_hit = SqliteDb::as_int(f[4]) != 0;
    const bool learned_here = !SqliteDb::is_null(learn_frame) && SqliteDb::as_int(learn_frame) == number;
    frames_done += state == FrameState::completed;
    frames_failed += state == FrameState::failed;
    grids_learned += learned_here;
    grids_cached += cache_hit;
    grids_reused += !cache_hit && !SqliteDb::is_null(learn_frame) && !learned_here;
    if (learned_here && !SqliteDb::is_null(learn_seconds)) learn_total += SqliteDb::as_real(learn_seconds);
    if (!SqliteDb::is_null(f[9])) {
      estimate_sum += SqliteDb::as_real(f[9]);
      ++estimates;
    }
    ++frames_total;
    if (!with_frames) continue;
    const FrameTiles& tiles = frame_tiles[number];
    json jf = {
        {"frame", number},
        {"state", to_text(state)},
        {"tiles_done", tiles.done},
        {"tiles_total", tiles.total},
        {"pixels_total", tiles.pixels},
        {"pixels_converged", tiles.pixels_done},
        {"estimate_series", series.count(number) ? series.at(number) : json::array()},
        {"render_seconds", tiles.seconds},
        {"finished_at", time_or_json_null(finished)},
        {"finished_seconds", real_or_json_null(finished)},
        {"grid",
         {{"digest", text_or_json_null(f[3])},
          {"cache_hit", cache_hit},
          {"learned_by_frame", SqliteDb::is_null(learn_frame) ? json(nullptr) : json(SqliteDb::as_int(learn_frame))}}},
        {"learn_seconds", learned_here ? real_or_json_null(learn_seconds) : json(nullptr)},
        {"image_digest", text_or_json_null(f[6])},
        {"estimated_rel_mse", real_or_json_null(f[9])}};
    if (!SqliteDb::is_null(f[7])) jf["error"] = SqliteDb::as_text(f[7]);
    frames.push_back(jf);
  }
  if (with_frames) j["frames"] = frames;
  j["estimated_rel_mse"] = estimates > 0 ? json(estimate_sum / double(estimates)) : json(nullptr);
  j["frames_total"] = frames_total;
  j["frames_done"] = frames_done;
  j["frames_failed"] = frames_failed;
  j["grids_learned"] = grids_learned;
  j["grids_reused"] = grids_reused;
  j["grid_cache_hits"] = grids_cached;
  if (j["request"].contains("frames") && grids_learned > 0) j["learn_seconds"] = learn_total;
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

StoreStatus JobStore::cancel_job(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto state = job_state_locked(id);
  if (!state) return StoreStatus::not_found;
  if (job_ended(*state)) return StoreStatus::conflict;
  transition::job_canceled(db_, id, now_seconds());
  transition::tasks_all_canceled(db_, id);
  transition::frames_all_canceled(db_, id);
  log_info("job canceled", {{"job", id}});
  return StoreStatus::ok;
}

std::string JobStore::register_worker(const std::string& name, int threads, const std::string& version) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::string id = "worker-" + random_hex(6);
  double t = now_seconds();
  db_.query("INSERT INTO workers(id, name, threads, registered, last_seen, version) VALUES(?,?,?,?,?,?)",
            {id, name, int64_t(threads), t, t, text_or_null(version)});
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
  const int n = int(transition::leases_expired(db_, now_seconds()));
  if (n > 0) {
    add_counter_locked("lease_expiries", n);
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
  // Two writes a lease were most of an idle farm's: with 1,000 workers polling, the expiry sweep (a scan
  // of the leased tasks) and the worker's last_seen ran hundreds of times a second. The sweep now runs
  // at most every quarter lease (and 1 s), last_seen is written at most once a second per worker.
  const double now = now_seconds();
  if (now - last_expiry_sweep_ >= std::min(1.0, policy_.lease_seconds / 4)) {
    expire_leases_locked();
    last_expiry_sweep_ = now;
  }
  seen_locked(worker_id, now);
  // A task this worker already holds is handed out again (leasing is idempotent); otherwise the first
  // queued task, in (job priority, job order, task order), that this worker has not failed, of an active
  // frame of a job the worker has not failed too often. Two steps, the job and then its first task by the
  // (job_id, state, ord) index, so that a lease costs the same for a job of 10 tasks or of 500 000 (a
  // long frame range): one ORDER BY over every queued task of the farm took 88 ms at 80 000 tasks.
  const std::string columns =
      "SELECT t.id, t.kind, t.job_id, t.x0, t.y0, t.x1, t.y1, j.request, fr.grid_digest, t.lease_id, t.frame "
      "FROM tasks t JOIN jobs j ON j.id = t.job_id JOIN frames fr ON fr.job_id = t.job_id AND fr.frame = t.frame ";
  const std::string job_takes_work = " j.state IN " + kSqlJobsTakingWork;
  auto rows = db_.query(columns + "WHERE t.state=" + sql(TaskState::leased) + " AND t.worker_id=? AND" +
                            job_takes_work + " AND fr.state=" + sql(FrameState::active) + " LIMIT 1",
                        {worker_id});
  if (rows.empty()) {
    for (const auto& job : db_.query("SELECT j.id FROM jobs j WHERE" + job_takes_work +
                                         " AND j.paused=0 AND (SELECT COUNT(*) FROM task_failures tf WHERE "
                                         "tf.job_id=j.id AND tf.worker_id=?) < ? ORDER BY j.priority DESC, j.seq ASC",
                                     {worker_id, int64_t(policy_.max_worker_failures)})) {
      rows = db_.query(columns + "WHERE t.job_id=? AND t.state=" + sql(TaskState::queued) +
                           " AND fr.state=" + sql(FrameState::active) +
                           " AND NOT EXISTS (SELECT 1 FROM task_failures tf WHERE tf.task_id=t.id AND tf.worker_id=?) "
                           "ORDER BY t.ord LIMIT 1",
                       {job[0], worker_id});
      if (!rows.empty()) break;
    }
  }
  if (rows.empty()) return std::nullopt;
  LeasedTask t = leased_task_from_row(rows[0]);
  if (t.kind == TaskKind::learn)
    for (const auto& p : db_.query("SELECT result FROM tasks WHERE job_id=? AND frame=? AND kind=" +
                                       sql(TaskKind::learn_part) + " ORDER BY ord",
                                   {t.job_id, int64_t(t.frame)}))
      t.parts.push_back(SqliteDb::as_text(p[0]));
  const double t_now = now_seconds();
  transition::task_leased(db_, t.task_id, t.lease_id, worker_id, t_now + policy_.lease_seconds);
  db_.query("UPDATE jobs SET started=COALESCE(started, ?) WHERE id=?", {t_now, t.job_id});
  refresh_job_state_locked(t.job_id);
  return t;
}

void JobStore::refresh_job_state_locked(const std::string& job_id) {
  const auto state = job_state_locked(job_id);
  if (!state || !job_takes_work(*state)) return;
  auto any = [&](const std::string& where) {
    return !db_.query("SELECT 1 FROM tasks WHERE job_id=? AND " + where + " LIMIT 1", {job_id}).empty();
  };
  // Rendering once a tile is out, or once learning is over and anything ran; learning while only
  // learning has run; queued before anything ran. With frames the states overlap (frame 2 learns
  // while frame 1 renders): a job that renders any frame is rendering.
  const std::string ran = sql_set({TaskState::leased, TaskState::done});
  const bool learning_pending = any("kind IN " + sql_set({TaskKind::learn, TaskKind::learn_part}) + " AND state IN " +
                                    sql_set({TaskState::blocked, TaskState::queued, TaskState::leased}));
  const bool any_ran = any("state IN " + ran);
  const bool tile_ran = any("kind=" + sql(TaskKind::tile) + " AND state IN " + ran);
  const JobState next = tile_ran || (!learning_pending && any_ran) ? JobState::rendering
                        : any_ran                                  ? JobState::learning
                                                                   : JobState::queued;
  if (next != *state) transition::job_progressed(db_, job_id, next);
}

StoreStatus JobStore::heartbeat(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                                double progress) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto task = task_row_locked(task_id);
  if (!task) return StoreStatus::not_found;
  if (task->job_state == JobState::canceled) return StoreStatus::gone;
  if (task->state != TaskState::leased || task->lease_id != lease_id || task->worker_id != worker_id)
    return StoreStatus::conflict;
  double t = now_seconds();
  db_.query("UPDATE tasks SET lease_expires=?, progress=? WHERE id=?", {t + policy_.lease_seconds, progress, task_id});
  seen_locked(worker_id, t);
  return StoreStatus::ok;
}

void JobStore::seen_locked(const std::string& worker_id, double now) {
  double& written = last_seen_written_[worker_id];
  if (now - written < 1.0) return;
  db_.query("UPDATE workers SET last_seen=? WHERE id=?", {now, worker_id});
  written = now;
}

void JobStore::learning_rounds_in_locked(const std::string& job_id, int frame, const json& request) {
  // Every released part of the frame is done: either learning stops here (the unreleased rounds are
  // dropped) or the next round is released. Decided inside the completion's transaction, so a crash
  // cannot lose it.
  const int64_t f = frame;
  const std::string parts_of_frame = "job_id=? AND frame=? AND kind=" + sql(TaskKind::learn_part);
  const bool waiting =
      !db_.query("SELECT 1 FROM tasks WHERE " + parts_of_frame + " AND state=" + sql(TaskState::blocked) + " LIMIT 1",
                 {job_id, f})
           .empty();
  bool stop = !waiting;
  if (waiting && learning_stops_) {
    std::vector<std::string> parts;
    for (const auto& p : db_.query(
             "SELECT result FROM tasks WHERE " + parts_of_frame + " AND state=" + sql(TaskState::done) + " ORDER BY x0",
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
  if (!stop) {
    transition::next_round_released(db_, job_id, f);
    return;
  }
  if (waiting) {
    const int64_t skipped = transition::held_rounds_dropped(db_, job_id, f);
    log_info("learning converged",
             {{"job", job_id}, {"frame", std::to_string(frame)}, {"parts_skipped", std::to_string(skipped)}});
  }
  transition::merge_released(db_, job_id, f);
}

// Whether every learning part of the frame that was released is done (the held-back rounds aside).
bool JobStore::learning_round_finished_locked(const std::string& job_id, int64_t frame) {
  return SqliteDb::as_int(
             db_.scalar("SELECT COUNT(*) FROM tasks WHERE job_id=? AND frame=? AND kind=" + sql(TaskKind::learn_part) +
                            " AND state NOT IN " + sql_set({TaskState::done, TaskState::blocked}),
                        {job_id, frame})) == 0;
}

JobStore::Completion JobStore::complete(const std::string& task_id, const std::string& worker_id,
                                        const std::string& lease_id, const std::string& result, double seconds,
                                        int64_t samples, const ResultCheck& validate) {
  (void)lease_id;  // a late result from an expired lease is still a correct, deterministic result
  std::optional<TaskRow> task;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    task = task_row_locked(task_id);
    if (!task) return {StoreStatus::not_found, "unknown task " + task_id};
    if (auto refused = completion_refused(*task, worker_id, result)) return *refused;
  }
  // Validation reads files: outside the lock.
  const std::string why = validate(task->kind, task->request, task->rect(), task->paths(), result);
  if (!why.empty()) return {StoreStatus::refused, why};
  std::lock_guard<std::mutex> lock(mutex_);
  Completion c;
  db_.transaction([&] {
    if (transition::task_done(db_, task_id, result, worker_id, seconds, samples, now_seconds()) == 0) {
      // Finished or canceled while its result was checked.
      const auto now = task_row_locked(task_id);
      c = now->state == TaskState::done && now->result == result ? Completion{StoreStatus::ok, "already done"}
          : now->state == TaskState::done
              ? Completion{StoreStatus::conflict, "task " + task_id + " is already done with a different result"}
              : Completion{StoreStatus::gone, "task " + task_id + " was canceled"};
      return;
    }
    if (task->kind == TaskKind::learn_part) learn_part_done_locked(*task);
    else if (task->kind == TaskKind::learn) learning_merged_locked(*task, result, seconds);
    else {
      c = tile_done_locked(*task);
      c.tile = true;
    }
  });
  refresh_job_state_locked(task->job_id);
  return c;
}

// A completion that cannot be taken as it stands: the job or task canceled, or the task already done.
std::optional<JobStore::Completion> JobStore::completion_refused(const TaskRow& task, const std::string& worker_id,
                                                                 const std::string& result) {
  if (task.job_state == JobState::canceled) return Completion{StoreStatus::gone, "job canceled"};
  if (task.state == TaskState::done) {
    if (task.result == result) return Completion{StoreStatus::ok, "already done (duplicate ignored)"};
    log_error("nondeterminism: a finished task was completed with a different result",
              {{"task", task.id}, {"stored", task.result}, {"received", result}, {"worker", worker_id}});
    return Completion{StoreStatus::conflict, "task " + task.id + " is already done with a different result"};
  }
  if (task.state == TaskState::canceled)
    return Completion{StoreStatus::gone, "task " + task.id + " was canceled (its frame failed)"};
  return std::nullopt;
}

void JobStore::learn_part_done_locked(const TaskRow& task) {
  if (learning_round_finished_locked(task.job_id, task.frame))
    learning_rounds_in_locked(task.job_id, int(task.frame), task.request);
}

// The frame's grid is learned: it serves this frame and every later frame of the range with the same
// learning inputs, and the grid cache.
void JobStore::learning_merged_locked(const TaskRow& task, const std::string& grid, double seconds) {
  const std::string& job_id = task.job_id;
  // Learning's cost is the compute time of its parts and the merge (the parts ran side by side).
  const double learn_seconds =
      seconds + SqliteDb::as_real(db_.scalar("SELECT COALESCE(SUM(seconds), 0) FROM tasks WHERE job_id=? AND "
                                             "frame=? AND kind=" +
                                                 sql(TaskKind::learn_part),
                                             {job_id, task.frame}));
  // The parts the merge added up (the rounds learning used: later ones are never handed out), whose
  // paths' radiance the frames of this grid count in their images.
  json parts = json::array();
  for (const auto& r : db_.query("SELECT result FROM tasks WHERE job_id=? AND frame=? AND kind=" +
                                     sql(TaskKind::learn_part) + " AND state=" + sql(TaskState::done) + " ORDER BY x0",
                                 {job_id, task.frame}))
    parts.push_back(SqliteDb::as_text(r[0]));
  db_.query("UPDATE frames SET grid_digest=?, prepass_parts=? WHERE job_id=? AND learn_frame=?",
            {grid, parts.dump(), job_id, task.frame});
  db_.query("UPDATE frames SET learn_seconds=? WHERE job_id=? AND frame=?", {learn_seconds, job_id, task.frame});
  const SqlValue key = db_.scalar("SELECT grid_key FROM frames WHERE job_id=? AND frame=?", {job_id, task.frame});
  db_.query("INSERT OR REPLACE INTO grid_cache(key, digest, learn_seconds, prepass_parts) VALUES(?,?,?,?)",
            {SqliteDb::as_text(key), grid, learn_seconds, parts.dump()});
  transition::tiles_released(db_, job_id, task.frame);
  if (!task.request.contains("frames"))
    db_.query("UPDATE jobs SET grid_digest=?, learn_seconds=? WHERE id=?", {grid, learn_seconds, job_id});
}

// The frame assembles once its last tile is in; the job once no frame renders any more.
JobStore::Completion JobStore::tile_done_locked(const TaskRow& task) {
  Completion c;
  const SqlValue left =
      db_.scalar("SELECT COUNT(*) FROM tasks WHERE job_id=? AND frame=? AND kind=" + sql(TaskKind::tile) +
                     " AND state!=" + sql(TaskState::done),
                 {task.job_id, task.frame});
  if (SqliteDb::as_int(left) != 0) return c;
  transition::frame_to_assembling(db_, task.job_id, task.frame);
  c.job_ready_to_assemble = task.job_id;
  c.frame = int(task.frame);
  if (db_.query("SELECT 1 FROM frames WHERE job_id=? AND state=" + sql(FrameState::active) + " LIMIT 1", {task.job_id})
          .empty())
    transition::job_to_assembling(db_, task.job_id);
  return c;
}

StoreStatus JobStore::fail(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                           const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto task = task_row_locked(task_id);
  if (!task) return StoreStatus::not_found;
  if (task->state != TaskState::leased || task->lease_id != lease_id) return StoreStatus::conflict;
  db_.query("INSERT INTO task_failures(task_id, job_id, worker_id, message, at) VALUES(?,?,?,?,?)",
            {task_id, task->job_id, worker_id, message.substr(0, 4000), now_seconds()});
  const SqlValue distinct =
      db_.scalar("SELECT COUNT(DISTINCT worker_id) FROM task_failures WHERE task_id=?", {task_id});
  log_warn("task failed on a worker", {{"task", task_id}, {"worker", worker_id}, {"message", message}});
  if (SqliteDb::as_int(distinct) >= policy_.max_task_failures) {
    transition::task_failed(db_, task_id);
    // The task's frame fails (and the frames that wait for its grid); the job's other frames go on.
    fail_frame_locked(task->job_id, int(task->frame),
                      "task " + task_id + " failed on " + std::to_string(policy_.max_task_failures) + " workers");
    return StoreStatus::ok;
  }
  transition::task_attempt_failed(db_, task_id);
  // No worker left that may take it: fail the job rather than leave it stuck.
  const SqlValue eligible = db_.scalar(
      "SELECT COUNT(*) FROM workers w WHERE NOT EXISTS (SELECT 1 FROM task_failures f WHERE f.task_id=? AND "
      "f.worker_id=w.id) "
      "AND (SELECT COUNT(*) FROM task_failures f WHERE f.job_id=? AND f.worker_id=w.id) < ? AND w.last_seen > ?",
      {task_id, task->job_id, int64_t(policy_.max_worker_failures), now_seconds() - 600});
  if (SqliteDb::as_int(eligible) == 0) fail_job_locked(task->job_id, "no worker left that may run task " + task_id);
  return StoreStatus::ok;
}

void JobStore::fail_job_locked(const std::string& job_id, const std::string& message) {
  transition::job_failed(db_, job_id, now_seconds(), message);
  transition::tasks_all_canceled(db_, job_id);
  transition::frames_all_failed(db_, job_id, message);
  log_error("job failed", {{"job", job_id}, {"message", message}});
}

void JobStore::fail_frame_locked(const std::string& job_id, int frame, const std::string& message) {
  transition::frames_failed_with(db_, job_id, frame, message);
  transition::tasks_of_failed_frames_canceled(db_, job_id);
  log_error("frame failed", {{"job", job_id}, {"frame", std::to_string(frame)}, {"message", message}});
  finish_job_if_done_locked(job_id);
}

void JobStore::finish_job_if_done_locked(const std::string& job_id) {
  if (!db_.query("SELECT 1 FROM frames WHERE job_id=? AND state IN " +
                     sql_set({FrameState::active, FrameState::assembling}) + " LIMIT 1",
                 {job_id})
           .empty())
    return;
  auto failed =
      db_.query("SELECT frame, error FROM frames WHERE job_id=? AND state=" + sql(FrameState::failed) + " ORDER BY ord",
                {job_id});
  if (failed.empty()) {
    transition::job_completed(db_, job_id, now_seconds());
    log_info("job completed", {{"job", job_id}});
    return;
  }
  std::string error = SqliteDb::as_text(failed[0][1]);
  if (job_is_range_locked(job_id)) {
    error = std::to_string(failed.size()) + " frame" + (failed.size() == 1 ? "" : "s") + " failed:";
    for (size_t i = 0; i < failed.size() && i < 20; ++i) {
      error += ' ';
      error += std::to_string(SqliteDb::as_int(failed[i][0]));
      if (i + 1 < failed.size()) error += ',';
    }
    if (failed.size() > 20) error += " ...";
    error += " (first: " + SqliteDb::as_text(failed[0][1]) + ")";
  }
  transition::job_failed(db_, job_id, now_seconds(), error);
  log_error("job failed", {{"job", job_id}, {"error", error}});
}

std::vector<TileRecord> JobStore::finished_tiles(const std::string& job_id, int frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<TileRecord> out;
  for (const auto& r : db_.query("SELECT x0, y0, x1, y1, result FROM tasks WHERE job_id=? AND frame=? AND kind=" +
                                     sql(TaskKind::tile) + " AND state=" + sql(TaskState::done),
                                 {job_id, int64_t(frame)}))
    out.push_back({{int(SqliteDb::as_int(r[0])), int(SqliteDb::as_int(r[1])), int(SqliteDb::as_int(r[2])),
                    int(SqliteDb::as_int(r[3]))},
                   SqliteDb::as_text(r[4])});
  return out;
}

std::vector<std::string> JobStore::prepass_parts(const std::string& job_id, int frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  const SqlValue v =
      db_.scalar("SELECT prepass_parts FROM frames WHERE job_id=? AND frame=?", {job_id, int64_t(frame)});
  if (SqliteDb::is_null(v)) return {};
  return json::parse(SqliteDb::as_text(v)).get<std::vector<std::string>>();
}

void JobStore::record_tile_errors(const std::string& task_id, const TileErrors& errors) {
  bool finite = std::isfinite(errors.luminance_sum);
  for (double e : errors.error_sums) finite = finite && std::isfinite(e);
  if (!finite) return;  // no estimate: the frame's series ends before this tile
  std::lock_guard<std::mutex> lock(mutex_);
  db_.query("UPDATE tasks SET luminance_sum=?, error_sums=? WHERE id=?",
            {errors.luminance_sum, json(errors.error_sums).dump(), task_id});
}

void JobStore::set_assembled(const std::string& job_id, int frame, const std::string& image_digest,
                             double estimated_rel_mse) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (transition::frame_completed(db_, job_id, frame, image_digest, now_seconds()) > 0)
    db_.query(
        "UPDATE frames SET estimated_rel_mse=? WHERE job_id=? AND frame=?",
        {std::isfinite(estimated_rel_mse) ? SqlValue(estimated_rel_mse) : SqlValue(nullptr), job_id, int64_t(frame)});
  log_info("frame assembled", {{"job", job_id},
                               {"frame", std::to_string(frame)},
                               {"image", image_digest},
                               {"estimated_rel_mse", std::to_string(estimated_rel_mse)}});
  if (!job_is_range_locked(job_id)) db_.query("UPDATE jobs SET image_digest=? WHERE id=?", {image_digest, job_id});
  finish_job_if_done_locked(job_id);
}

void JobStore::set_frame_failed(const std::string& job_id, int frame, const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  transition::frame_assembly_failed(db_, job_id, frame);
  fail_frame_locked(job_id, frame, message);
}

std::vector<std::pair<std::string, int>> JobStore::frames_to_assemble() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::pair<std::string, int>> out;
  for (const auto& r :
       db_.query("SELECT f.job_id, f.frame FROM frames f JOIN jobs j ON j.id = f.job_id WHERE f.state=" +
                 sql(FrameState::assembling) + " AND j.state NOT IN " +
                 sql_set({JobState::failed, JobState::canceled}) + " ORDER BY j.seq, f.ord"))
    out.push_back({SqliteDb::as_text(r[0]), int(SqliteDb::as_int(r[1]))});
  return out;
}

void JobStore::add_counter(const std::string& name, int64_t n) {
  std::lock_guard<std::mutex> lock(mutex_);
  add_counter_locked(name, n);
}

JobStore::RetentionResult JobStore::delete_jobs_ended_before(double before) {
  std::lock_guard<std::mutex> lock(mutex_);
  RetentionResult out;
  for (const auto& r : db_.query("SELECT id FROM jobs WHERE state IN " +
                                     sql_set({JobState::completed, JobState::failed, JobState::canceled}) +
                                     " AND finished < ? ORDER BY seq",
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
    auto add_parts = [&](const SqlValue& v) {
      if (SqliteDb::is_null(v)) return;
      const json parts = json::parse(SqliteDb::as_text(v), nullptr, false);
      if (parts.is_array())
        for (const auto& d : parts)
          if (d.is_string()) out.referenced.insert(d.get<std::string>());
    };
    for (const auto& r : db_.query("SELECT grid_digest, image_digest, prepass_parts FROM frames")) {
      add(r[0]);
      add(r[1]);
      add_parts(r[2]);
    }
    // A cached grid lives as long as a job uses it (the cache is for jobs submitted again while their
    // predecessors are kept), and the learning parts it counts with it.
    for (const auto& r : db_.query("SELECT key, digest, prepass_parts FROM grid_cache")) {
      if (!out.referenced.count(SqliteDb::as_text(r[1]))) db_.query("DELETE FROM grid_cache WHERE key=?", {r[0]});
      else add_parts(r[2]);
    }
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
      SqliteDb::as_int(db_.scalar("SELECT COUNT(*) FROM workers WHERE last_seen > ?", {now_seconds() - 120}));
  for (const auto& r : db_.query("SELECT name, value FROM counters"))
    m["counters"][SqliteDb::as_text(r[0])] = SqliteDb::as_int(r[1]);
  return m;
}

void JobStore::delete_job_rows_locked(const std::string& job_id) {
  for (const char* table : {"tasks", "frames", "task_failures"})
    db_.query(std::string("DELETE FROM ") + table + " WHERE job_id=?", {job_id});
  db_.query("DELETE FROM jobs WHERE id=?", {job_id});
}

StoreStatus JobStore::set_paused(const std::string& job_id, bool paused) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto state = job_state_locked(job_id);
  if (!state) return StoreStatus::not_found;
  if (job_ended(*state)) return StoreStatus::conflict;
  db_.query("UPDATE jobs SET paused=? WHERE id=?", {int64_t(paused), job_id});
  log_info(paused ? "job paused" : "job resumed", {{"job", job_id}});
  return StoreStatus::ok;
}

StoreStatus JobStore::requeue_failed(const std::string& job_id, int64_t* applied) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto state = job_state_locked(job_id);
  if (!state) return StoreStatus::not_found;
  if (*state == JobState::canceled) return StoreStatus::conflict;
  const json request = json::parse(SqliteDb::as_text(db_.scalar("SELECT request FROM jobs WHERE id=?", {job_id})));
  *applied = 0;
  db_.transaction([&] {
    const auto frames = db_.query(
        "SELECT frame, learn_frame, grid_digest FROM frames WHERE job_id=? AND state=" + sql(FrameState::failed),
        {job_id});
    std::set<int64_t> relearn;  // frames whose learning failed (or was canceled with the job)
    for (const auto& f : frames) {
      // A frame renders at once when it has its grid or needs none (no prepass); else its tiles wait
      // for the grid of the frame that learns it, whose learning is put back below.
      const int64_t frame = SqliteDb::as_int(f[0]);
      const bool has_grid = !SqliteDb::is_null(f[2]) || SqliteDb::is_null(f[1]);
      *applied += transition::tasks_requeued(db_, job_id, frame, TaskKind::tile,
                                             has_grid ? TaskState::queued : TaskState::blocked);
      if (!has_grid) relearn.insert(SqliteDb::as_int(f[1]));
      transition::frame_requeued(db_, job_id, frame);
    }
    const bool may_stop = learning_may_stop_early(job_request_from_json(request).frame.learn_settings());
    for (const int64_t g : relearn) *applied += learning_requeued_locked(job_id, g, may_stop, request);
    if (!frames.empty()) {
      transition::job_requeued(db_, job_id);
      refresh_job_state_locked(job_id);
    }
  });
  log_info("failed tasks requeued", {{"job", job_id}, {"tasks", std::to_string(*applied)}});
  return StoreStatus::ok;
}

// A failed frame's learning put back: each part to the state it had, queued if its round had been
// released (a part of it was done or failed, or the round is never held back), blocked otherwise, so
// the stopping rule decides again from the same finished rounds what it decided before; the merge
// waits for the parts. Returns the tasks put back.
int64_t JobStore::learning_requeued_locked(const std::string& job_id, int64_t frame, bool may_stop,
                                           const json& request) {
  int64_t n = 0;
  if (may_stop) n += transition::held_rounds_restored(db_, job_id, frame, kLearnMinRounds);
  n += transition::tasks_requeued(db_, job_id, frame, TaskKind::learn_part, TaskState::queued);
  n += transition::tasks_requeued(db_, job_id, frame, TaskKind::learn, TaskState::blocked);
  // Nothing of the frame's learning left to run: release the next round or the merge, as complete() would.
  if (learning_round_finished_locked(job_id, frame)) learning_rounds_in_locked(job_id, int(frame), request);
  return n;
}

StoreStatus JobStore::delete_job(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto state = job_state_locked(job_id);
  if (!state) return StoreStatus::not_found;
  if (!job_ended(*state)) return StoreStatus::conflict;
  db_.transaction([&] { delete_job_rows_locked(job_id); });
  log_info("job deleted", {{"job", job_id}});
  return StoreStatus::ok;
}

StoreStatus JobStore::remove_worker(const std::string& worker_id, int64_t* applied) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (db_.query("SELECT 1 FROM workers WHERE id=?", {worker_id}).empty()) return StoreStatus::not_found;
  *applied = transition::worker_leases_returned(db_, worker_id);
  db_.query("DELETE FROM workers WHERE id=?", {worker_id});
  last_seen_written_.erase(worker_id);
  log_info("worker removed", {{"worker", worker_id}, {"tasks_requeued", std::to_string(*applied)}});
  return StoreStatus::ok;
}

json JobStore::workers_json() {
  std::lock_guard<std::mutex> lock(mutex_);
  json list = json::array();
  for (const auto& r : db_.query(
           "SELECT w.id, w.name, w.threads, w.registered, w.last_seen, w.draining, w.version, "
           "(SELECT t.id FROM tasks t WHERE t.worker_id=w.id AND t.state=" +
           sql(TaskState::leased) +
           " LIMIT 1), "
           "(SELECT COUNT(*) FROM tasks t WHERE t.worker_id=w.id AND t.state=" +
           sql(TaskState::done) +
           "), "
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

// Jobs -> frames -> tasks, and workers, persisted in SQLite (WAL) before anything is acknowledged. All
// methods are serialised by one mutex (SQLite has one writer anyway). The states are server/farm_states.h,
// every change of one a function of server/farm_transitions.h; this file decides which, and when:
// - a frame fails when a task of it, or of the frame whose grid it reuses, failed on 3 workers (the
//   job's other frames go on); a job fails once no frame is active or assembling and any failed;
// - a task is (frame, tile), (frame, learning part) or (frame, learning merge); a tile is blocked while
//   its frame's grid is to be learned, a learning part while its round waits for the stopping rule.
// Answers are StoreStatus: the HTTP API alone maps them to status codes.
#pragma once
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

#include "common/farm/frame_params.h"
#include "common/image/image.h"
#include "server/estimate_series.h"
#include "server/farm_states.h"
#include "server/sqlite_db.h"

namespace envgrid {

struct LeasePolicy {
  double lease_seconds = 60;
  int max_task_failures = 3;    // different workers
  int max_worker_failures = 3;  // per job, before the worker is kept away from it
  int learn_parts = 8;          // learning of a frame is split into this many tasks (any split gives the same grid)
};

// The learning paths [begin, end) of a learn_part task.
struct PathRange {
  uint64_t begin = 0, end = 0;
};

struct LeasedTask {
  std::string task_id, lease_id, job_id, grid_digest;
  TaskKind kind = TaskKind::tile;
  int frame = 0;  // the frame number (0 for a still job)
  PixelRect rect;
  nlohmann::json job;              // the JobRequest
  PathRange paths;                 // learn_part tasks
  std::vector<std::string> parts;  // learn (merge) tasks: the digests of the finished parts, in path order
};

// What a store operation found: done, no such row, a state that refuses it, a job or task that is gone
// (canceled), or a result refused by validation.
enum class StoreStatus { ok, not_found, conflict, gone, refused };

struct TileRecord {
  PixelRect rect;
  std::string result;
};

class JobStore {
 public:
  JobStore(const std::string& db_path, LeasePolicy policy);

  // Creates the job, its frames (request.frame_numbers()) and their tasks; grid_keys[i] names frame i's
  // learning inputs: a frame learns unless the grid cache holds its key or an earlier frame of the job
  // learns the same key (then its tiles wait for that frame's grid).
  std::string create_job(const JobRequest& request, const std::vector<std::string>& grid_keys);
  // with_frames false leaves out the per-frame list (its counts stay): the dashboard feed's rows.
  std::optional<nlohmann::json> job_json(const std::string& id, bool with_frames = true);
  nlohmann::json jobs_json(bool with_frames = true);
  // not_found, or conflict when the job has ended.
  StoreStatus cancel_job(const std::string& id);

  std::string register_worker(const std::string& name, int threads, const std::string& version = "");
  // Drain: the worker gets no new task (its lease requests answer 410) and finishes the one it holds.
  // False for an unknown worker.
  bool drain_worker(const std::string& id);
  enum class WorkerState { unknown, active, draining };
  WorkerState worker_state(const std::string& id);
  std::optional<LeasedTask> lease(const std::string& worker_id);
  // ok: go on; not_found: unknown task; conflict: lease lost; gone: job canceled.
  StoreStatus heartbeat(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                        double progress);

  struct Completion {
    StoreStatus status = StoreStatus::ok;
    std::string message;
    std::string job_ready_to_assemble;  // set when this completion finished the last tile of a frame ...
    int frame = 0;                      // ... this one
    bool tile = false;                  // a tile was taken (its error goes to record_tile_error)
  };
  // validate(kind, job request json, rect, path range, result digest) returns an empty string or the reason to refuse.
  using ResultCheck = std::function<std::string(TaskKind, const nlohmann::json&, const PixelRect&, const PathRange&,
                                                const std::string&)>;
  Completion complete(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                      const std::string& result, double seconds, int64_t samples, const ResultCheck& validate);
  // not_found: unknown task; conflict: the lease is not (or no longer) this one.
  StoreStatus fail(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                   const std::string& message);
  // Whether learning stops after these parts (result digests of whole rounds, in path order); unset, or
  // throwing, means learn the next round.
  void set_learning_stop_rule(std::function<bool(const nlohmann::json&, const std::vector<std::string>&)> rule) {
    learning_stops_ = std::move(rule);
  }

  std::vector<TileRecord> finished_tiles(const std::string& job_id, int frame);
  // The learning parts (result digests, in path order) whose paths' radiance the frame counts: those
  // its grid was merged from, in this job or, for a grid cache hit, the job that learned it.
  std::vector<std::string> prepass_parts(const std::string& job_id, int frame);
  // A finished tile's luminance and error sums (tile_errors), for its frame's estimate series.
  void record_tile_errors(const std::string& task_id, const TileErrors& errors);
  // The frame's EXR is stored: completed, with the EXR's estimatedRelMSE (not finite: kept as null).
  void set_assembled(const std::string& job_id, int frame, const std::string& image_digest, double estimated_rel_mse);
  void set_frame_failed(const std::string& job_id, int frame, const std::string& message);
  // Frames left in `assembling` by a crash, to assemble again at start-up: (job, frame).
  std::vector<std::pair<std::string, int>> frames_to_assemble();
  int expire_leases();

  nlohmann::json metrics();
  void add_counter(const std::string& name, int64_t n);

  // Retention: deletes the jobs (with their frames, tasks and failures) that ended (completed, failed,
  // canceled) before `before` (Unix seconds), and the grid-cache entries no remaining job uses; returns
  // the deleted job ids and every asset digest still referenced (requests' scene files and maps, task
  // results, grids, images).
  struct RetentionResult {
    std::vector<std::string> deleted_jobs;
    std::set<std::string> referenced;
  };
  RetentionResult delete_jobs_ended_before(double before);

  // The dashboard's actions (and the API's). Each answers ok, not_found (no such job or worker) or
  // conflict (not in a state that allows it); *applied says how many tasks or rows it changed.
  // Pause: no new task of the job is leased (running ones finish); resume undoes it.
  StoreStatus set_paused(const std::string& job_id, bool paused);
  // Every failed frame is active again, and the job with it: its failed and canceled tasks go back
  // (failure history cleared): tiles queued, or blocked while the frame's grid is still to be learned;
  // learning parts as their round was (released or held back), the merge blocked until they are in.
  StoreStatus requeue_failed(const std::string& job_id, int64_t* applied);
  // Deletes an ended job (completed, failed, canceled) with its frames, tasks and failures.
  StoreStatus delete_job(const std::string& job_id);
  // Forgets a worker: its leased tasks are queued again at once; if it asks again it is told it is not
  // registered (a running worker registers anew).
  StoreStatus remove_worker(const std::string& worker_id, int64_t* applied);
  // Every worker: name, version, threads, last seen, draining, current task, tasks done and failed.
  nlohmann::json workers_json();
  // One frame's tasks: kind, state, rectangle, worker, attempts (failures), seconds.
  std::optional<nlohmann::json> tasks_json(const std::string& job_id, std::optional<int> frame);

 private:
  // A job being created: what its frames share, and the counts create_job logs.
  struct NewJob {
    std::string id;
    const JobRequest* request = nullptr;
    bool prepass = false, may_stop = false;
    std::vector<PixelRect> buckets;
    uint64_t paths = 0;
    std::vector<std::pair<uint64_t, uint64_t>> ranges;  // learning parts' path ranges
    std::map<std::string, int> learned_by;              // grid key -> the frame of this job that learns it
    int cache_hits = 0, reused = 0, learned = 0;
  };
  void insert_frame_locked(NewJob& job, size_t fi, int frame, const std::string& key);
  // A task's row, with its job's state and request.
  struct TaskRow {
    std::string id, job_id, lease_id, worker_id, result;
    TaskState state = TaskState::queued;
    TaskKind kind = TaskKind::tile;
    JobState job_state = JobState::queued;
    int64_t frame = 0, x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // a tile's rectangle; a learning part's paths x0..x1
    nlohmann::json request;
    PixelRect rect() const;
    PathRange paths() const;
  };
  std::optional<TaskRow> task_row_locked(const std::string& task_id);
  static LeasedTask leased_task_from_row(const SqlRow& row);
  std::optional<JobState> job_state_locked(const std::string& job_id);
  bool job_is_range_locked(const std::string& job_id);
  void add_counter_locked(const std::string& name, int64_t n);
  std::optional<Completion> completion_refused(const TaskRow& task, const std::string& worker_id,
                                               const std::string& result);
  void learn_part_done_locked(const TaskRow& task);
  void learning_merged_locked(const TaskRow& task, const std::string& grid, double seconds);
  Completion tile_done_locked(const TaskRow& task);
  bool learning_round_finished_locked(const std::string& job_id, int64_t frame);
  int64_t learning_requeued_locked(const std::string& job_id, int64_t frame, bool may_stop,
                                   const nlohmann::json& request);
  void job_progress_json_locked(const std::string& id, double started, double finished, nlohmann::json& j);
  std::map<int64_t, nlohmann::json> estimate_series_locked(const std::string& id,
                                                           const std::map<int64_t, int64_t>& pixels);
  void job_frames_json_locked(const std::string& id, bool with_frames, nlohmann::json& j);
  int expire_leases_locked();
  void refresh_job_state_locked(const std::string& job_id);
  void learning_rounds_in_locked(const std::string& job_id, int frame, const nlohmann::json& request);
  void fail_job_locked(const std::string& job_id, const std::string& message);
  void fail_frame_locked(const std::string& job_id, int frame, const std::string& message);
  void finish_job_if_done_locked(const std::string& job_id);
  void delete_job_rows_locked(const std::string& job_id);  // the job, its frames, tasks and failures
  SqliteDb db_;
  std::function<bool(const nlohmann::json&, const std::vector<std::string>&)> learning_stops_;
  LeasePolicy policy_;
  std::mutex mutex_;
  // A worker seen (lease, heartbeat): its last_seen written when a second old (the API's seconds are whole).
  void seen_locked(const std::string& worker_id, double now);
  std::unordered_map<std::string, double> last_seen_written_;
  double last_expiry_sweep_ = 0;  // when lease() last returned expired leases to the queue
};

// The store's tables, created when missing, and the columns and rows an older state folder lacks.
void create_farm_schema(SqliteDb& db);

double now_seconds();
std::string random_hex(size_t bytes);
std::string rfc3339(double unix_seconds);

}  // namespace envgrid

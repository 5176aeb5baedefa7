// Jobs -> tasks -> workers as explicit state machines, persisted in SQLite (WAL) before anything is
// acknowledged. All methods are serialised by one mutex (SQLite has one writer anyway).
//
// Job:   queued -> learning -> rendering -> assembling -> completed;  any -> failed | canceled
// Frame: active -> assembling -> completed;  active -> failed (a task of it, or of the frame whose grid
//        it reuses, failed on 3 workers; the job's other frames go on) | canceled. A job fails once no
//        frame is active or assembling and any failed.
// Task:  (frame, tile), (frame, learning part), (frame, learning merge):
//        blocked (tile waiting for its frame's grid) -> queued -> leased -> done;  leased -> queued on
//        expiry or a worker's failure; -> failed after failures on 3 different workers; -> canceled
#pragma once
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "common/farm/frame_params.h"
#include "common/image/image.h"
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
  std::string task_id, lease_id, kind, job_id, grid_digest;
  int frame = 0;  // the frame number (0 for a still job)
  PixelRect rect;
  nlohmann::json job;              // the JobRequest
  PathRange paths;                 // learn_part tasks
  std::vector<std::string> parts;  // learn (merge) tasks: the digests of the finished parts, in path order
};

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
  // 200 canceled, 404 unknown, 409 already finished.
  int cancel_job(const std::string& id);

  std::string register_worker(const std::string& name, int threads, const std::string& version = "");
  // Drain: the worker gets no new task (its lease requests answer 410) and finishes the one it holds.
  // False for an unknown worker.
  bool drain_worker(const std::string& id);
  enum class WorkerState { unknown, active, draining };
  WorkerState worker_state(const std::string& id);
  std::optional<LeasedTask> lease(const std::string& worker_id);
  // 200 continue, 404 unknown task, 409 lease lost, 410 job canceled.
  int heartbeat(const std::string& task_id, const std::string& worker_id, const std::string& lease_id, double progress);

  struct Completion {
    int status = 200;
    std::string message;
    std::string job_ready_to_assemble;  // set when this completion finished the last tile of a frame ...
    int frame = 0;                      // ... this one
  };
  // validate(kind, job request json, rect, path range, result digest) returns an empty string or the reason to refuse.
  Completion complete(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
                      const std::string& result, double seconds, int64_t samples,
                      const std::function<std::string(const std::string&, const nlohmann::json&, const PixelRect&,
                                                      const PathRange&, const std::string&)>& validate);
  int fail(const std::string& task_id, const std::string& worker_id, const std::string& lease_id,
           const std::string& message);
  // Whether learning stops after these parts (result digests of whole rounds, in path order); unset, or
  // throwing, means learn the next round.
  void set_learning_stop_rule(std::function<bool(const nlohmann::json&, const std::vector<std::string>&)> rule) {
    learning_stops_ = std::move(rule);
  }

  std::vector<TileRecord> finished_tiles(const std::string& job_id, int frame);
  void set_assembled(const std::string& job_id, int frame, const std::string& image_digest);
  void set_frame_failed(const std::string& job_id, int frame, const std::string& message);
  void set_job_failed(const std::string& job_id, const std::string& message);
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

  // The dashboard's actions (and the API's). Each returns an HTTP status: 200, 404 (no such job or
  // worker) or 409 (not in a state that allows it); *applied says how many tasks or rows it changed.
  // Pause: no new task of the job is leased (running ones finish); resume undoes it.
  int set_paused(const std::string& job_id, bool paused);
  // Every failed frame is active again, and the job with it: its failed and canceled tasks go back
  // (failure history cleared): tiles queued, or blocked while the frame's grid is still to be learned;
  // learning parts as their round was (released or held back), the merge blocked until they are in.
  int requeue_failed(const std::string& job_id, int64_t* applied);
  // Deletes an ended job (completed, failed, canceled) with its frames, tasks and failures.
  int delete_job(const std::string& job_id);
  // Forgets a worker: its leased tasks are queued again at once; if it asks again it is told it is not
  // registered (a running worker registers anew).
  int remove_worker(const std::string& worker_id, int64_t* applied);
  // Every worker: name, version, threads, last seen, draining, current task, tasks done and failed.
  nlohmann::json workers_json();
  // One frame's tasks: kind, state, rectangle, worker, attempts (failures), seconds.
  std::optional<nlohmann::json> tasks_json(const std::string& job_id, std::optional<int> frame);

 private:
  int expire_leases_locked();
  void refresh_job_state_locked(const std::string& job_id);
  void learning_rounds_in_locked(const std::string& job_id, int frame, const nlohmann::json& request);
  void fail_frame_locked(const std::string& job_id, int frame, const std::string& message);
  void finish_job_if_done_locked(const std::string& job_id);
  void delete_job_rows_locked(const std::string& job_id);  // the job, its frames, tasks and failures
  SqliteDb db_;
  std::function<bool(const nlohmann::json&, const std::vector<std::string>&)> learning_stops_;
  LeasePolicy policy_;
  std::mutex mutex_;
};

double now_seconds();
std::string random_hex(size_t bytes);
std::string rfc3339(double unix_seconds);

}  // namespace envgrid

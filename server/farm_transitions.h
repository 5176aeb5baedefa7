// Every change of a job's, a frame's or a task's state, one function each. Each names the states it
// moves from in its statement, so a row in any other state is left as it is, and returns how many rows
// moved (0: refused). Callers hold the store's lock; several run inside one transaction.
#pragma once
#include <cstdint>
#include <string>

#include "server/farm_states.h"
#include "server/sqlite_db.h"

namespace envgrid::transition {

// Jobs.
// queued | learning | rendering -> `next` (one of those three: what has run so far says which).
int64_t job_progressed(SqliteDb& db, const std::string& job, JobState next);
// queued | learning | rendering -> assembling: no frame renders any more.
int64_t job_to_assembling(SqliteDb& db, const std::string& job);
// not ended -> completed / failed / canceled, stamped `at`.
int64_t job_completed(SqliteDb& db, const std::string& job, double at);
int64_t job_failed(SqliteDb& db, const std::string& job, double at, const std::string& error);
int64_t job_canceled(SqliteDb& db, const std::string& job, double at);
// any but canceled -> queued, its end and error cleared: failed frames were put back.
int64_t job_requeued(SqliteDb& db, const std::string& job);

// Frames.
int64_t frame_to_assembling(SqliteDb& db, const std::string& job, int64_t frame);  // active -> assembling
int64_t frame_completed(SqliteDb& db, const std::string& job, int64_t frame, const std::string& image, double at);
// assembling -> active: its assembly failed (the frame then fails as an active frame does).
int64_t frame_assembly_failed(SqliteDb& db, const std::string& job, int64_t frame);
// active -> failed: the frame and every frame that waits for its grid.
int64_t frames_failed_with(SqliteDb& db, const std::string& job, int64_t frame, const std::string& error);
// active | assembling -> failed / canceled: every frame of the job.
int64_t frames_all_failed(SqliteDb& db, const std::string& job, const std::string& error);
int64_t frames_all_canceled(SqliteDb& db, const std::string& job);
int64_t frame_requeued(SqliteDb& db, const std::string& job, int64_t frame);  // failed -> active

// Tasks.
// queued -> leased, or a lease the same worker holds renewed (leasing is idempotent).
int64_t task_leased(SqliteDb& db, const std::string& task, const std::string& lease, const std::string& worker,
                    double expires);
int64_t leases_expired(SqliteDb& db, double now);  // leased -> queued, every lease past its time
// any but done | canceled -> done: a late result of an expired lease is still the task's result; `now`
// is its finish time (the frame's estimate series).
int64_t task_done(SqliteDb& db, const std::string& task, const std::string& result, const std::string& worker,
                  double seconds, int64_t samples, double now);
int64_t task_attempt_failed(SqliteDb& db, const std::string& task);  // leased -> queued, for another worker
int64_t task_failed(SqliteDb& db, const std::string& task);          // leased -> failed, for good
// blocked | queued | leased -> canceled: every task of the job, or of its failed frames.
int64_t tasks_all_canceled(SqliteDb& db, const std::string& job);
int64_t tasks_of_failed_frames_canceled(SqliteDb& db, const std::string& job);
// blocked -> queued: the tiles of the active frames that wait for `learn_frame`'s grid.
int64_t tiles_released(SqliteDb& db, const std::string& job, int64_t learn_frame);
// blocked -> queued: the frame's learning merge (every part it needs is in), or its next round of parts.
int64_t merge_released(SqliteDb& db, const std::string& job, int64_t frame);
int64_t next_round_released(SqliteDb& db, const std::string& job, int64_t frame);
// blocked -> gone: the rounds a converged learning never needs.
int64_t held_rounds_dropped(SqliteDb& db, const std::string& job, int64_t frame);
// failed | canceled -> `to` (queued or blocked), failures forgotten: a frame's tasks of `kind` put back.
int64_t tasks_requeued(SqliteDb& db, const std::string& job, int64_t frame, TaskKind kind, TaskState to);
// canceled -> blocked: learning parts of rounds from `first_held_round` on that no part of ran, as they
// were before the frame failed (held back for the stopping rule).
int64_t held_rounds_restored(SqliteDb& db, const std::string& job, int64_t frame, int64_t first_held_round);
int64_t worker_leases_returned(SqliteDb& db, const std::string& worker);  // leased -> queued: worker removed

}  // namespace envgrid::transition

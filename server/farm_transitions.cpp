#include "server/farm_transitions.h"

namespace envgrid::transition {

namespace {
const std::string kJobNotEnded =
    sql_set({JobState::queued, JobState::learning, JobState::rendering, JobState::assembling});
const std::string kFrameUnfinished = sql_set({FrameState::active, FrameState::assembling});
const std::string kTaskOpen = sql_set({TaskState::blocked, TaskState::queued, TaskState::leased});
const std::string kTaskEnded = sql_set({TaskState::failed, TaskState::canceled});

int64_t run(SqliteDb& db, const std::string& statement, const std::vector<SqlValue>& params) {
  db.query(statement, params);
  return db.changes();
}
}  // namespace

int64_t job_progressed(SqliteDb& db, const std::string& job, JobState next) {
  if (!job_takes_work(next)) throw std::logic_error("job_progressed: to a state that takes no work");
  return run(db, "UPDATE jobs SET state=? WHERE id=? AND state IN " + kSqlJobsTakingWork, {to_text(next), job});
}

int64_t job_to_assembling(SqliteDb& db, const std::string& job) {
  return run(db,
             "UPDATE jobs SET state=" + sql(JobState::assembling) + " WHERE id=? AND state IN " + kSqlJobsTakingWork,
             {job});
}

int64_t job_completed(SqliteDb& db, const std::string& job, double at) {
  return run(
      db, "UPDATE jobs SET state=" + sql(JobState::completed) + ", finished=? WHERE id=? AND state IN " + kJobNotEnded,
      {at, job});
}

int64_t job_failed(SqliteDb& db, const std::string& job, double at, const std::string& error) {
  return run(db,
             "UPDATE jobs SET state=" + sql(JobState::failed) + ", finished=?, error=? WHERE id=? AND state IN " +
                 kJobNotEnded,
             {at, error, job});
}

int64_t job_canceled(SqliteDb& db, const std::string& job, double at) {
  return run(
      db, "UPDATE jobs SET state=" + sql(JobState::canceled) + ", finished=? WHERE id=? AND state IN " + kJobNotEnded,
      {at, job});
}

int64_t job_requeued(SqliteDb& db, const std::string& job) {
  return run(db,
             "UPDATE jobs SET state=" + sql(JobState::queued) +
                 ", finished=NULL, error=NULL WHERE id=? AND state != " + sql(JobState::canceled),
             {job});
}

int64_t frame_to_assembling(SqliteDb& db, const std::string& job, int64_t frame) {
  return run(db,
             "UPDATE frames SET state=" + sql(FrameState::assembling) +
                 " WHERE job_id=? AND frame=? AND state=" + sql(FrameState::active),
             {job, frame});
}

int64_t frame_completed(SqliteDb& db, const std::string& job, int64_t frame, const std::string& image, double at) {
  return run(db,
             "UPDATE frames SET state=" + sql(FrameState::completed) +
                 ", image_digest=?, finished=? WHERE job_id=? AND frame=? AND state=" + sql(FrameState::assembling),
             {image, at, job, frame});
}

int64_t frame_assembly_failed(SqliteDb& db, const std::string& job, int64_t frame) {
  return run(db,
             "UPDATE frames SET state=" + sql(FrameState::active) +
                 " WHERE job_id=? AND frame=? AND state=" + sql(FrameState::assembling),
             {job, frame});
}

int64_t frames_failed_with(SqliteDb& db, const std::string& job, int64_t frame, const std::string& error) {
  return run(db,
             "UPDATE frames SET state=" + sql(FrameState::failed) +
                 ", error=? WHERE job_id=? AND (frame=? OR learn_frame=?) AND state=" + sql(FrameState::active),
             {error, job, frame, frame});
}

int64_t frames_all_failed(SqliteDb& db, const std::string& job, const std::string& error) {
  return run(db,
             "UPDATE frames SET state=" + sql(FrameState::failed) + ", error=? WHERE job_id=? AND state IN " +
                 kFrameUnfinished,
             {error, job});
}

int64_t frames_all_canceled(SqliteDb& db, const std::string& job) {
  return run(
      db, "UPDATE frames SET state=" + sql(FrameState::canceled) + " WHERE job_id=? AND state IN " + kFrameUnfinished,
      {job});
}

int64_t frame_requeued(SqliteDb& db, const std::string& job, int64_t frame) {
  return run(db,
             "UPDATE frames SET state=" + sql(FrameState::active) +
                 ", error=NULL WHERE job_id=? AND frame=? AND state=" + sql(FrameState::failed),
             {job, frame});
}

int64_t task_leased(SqliteDb& db, const std::string& task, const std::string& lease, const std::string& worker,
                    double expires) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::leased) +
                 ", lease_id=?, worker_id=?, lease_expires=? WHERE id=? AND (state=" + sql(TaskState::queued) +
                 " OR (state=" + sql(TaskState::leased) + " AND worker_id=?))",
             {lease, worker, expires, task, worker});
}

int64_t leases_expired(SqliteDb& db, double now) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::queued) +
                 ", lease_id=NULL, progress=0 WHERE state=" + sql(TaskState::leased) + " AND lease_expires < ?",
             {now});
}

int64_t task_done(SqliteDb& db, const std::string& task, const std::string& result, const std::string& worker,
                  double seconds, int64_t samples, double now) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::done) +
                 ", result=?, worker_id=?, seconds=?, samples=?, progress=1, finished=? WHERE id=? AND state NOT IN " +
                 sql_set({TaskState::done, TaskState::canceled}),
             {result, worker, seconds, samples, now, task});
}

int64_t task_attempt_failed(SqliteDb& db, const std::string& task) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::queued) +
                 ", lease_id=NULL, worker_id=NULL WHERE id=? AND state=" + sql(TaskState::leased),
             {task});
}

int64_t task_failed(SqliteDb& db, const std::string& task) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::failed) +
                 ", lease_id=NULL WHERE id=? AND state=" + sql(TaskState::leased),
             {task});
}

int64_t tasks_all_canceled(SqliteDb& db, const std::string& job) {
  return run(db, "UPDATE tasks SET state=" + sql(TaskState::canceled) + " WHERE job_id=? AND state IN " + kTaskOpen,
             {job});
}

int64_t tasks_of_failed_frames_canceled(SqliteDb& db, const std::string& job) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::canceled) + " WHERE job_id=? AND state IN " + kTaskOpen +
                 " AND frame IN (SELECT frame FROM frames WHERE job_id=? AND state=" + sql(FrameState::failed) + ")",
             {job, job});
}

int64_t tiles_released(SqliteDb& db, const std::string& job, int64_t learn_frame) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::queued) + " WHERE job_id=? AND kind=" + sql(TaskKind::tile) +
                 " AND state=" + sql(TaskState::blocked) +
                 " AND frame IN (SELECT frame FROM frames WHERE job_id=? AND learn_frame=? AND state=" +
                 sql(FrameState::active) + ")",
             {job, job, learn_frame});
}

int64_t merge_released(SqliteDb& db, const std::string& job, int64_t frame) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::queued) + " WHERE job_id=? AND frame=? AND kind=" +
                 sql(TaskKind::learn) + " AND state=" + sql(TaskState::blocked),
             {job, frame});
}

int64_t next_round_released(SqliteDb& db, const std::string& job, int64_t frame) {
  const std::string held =
      "job_id=? AND frame=? AND kind=" + sql(TaskKind::learn_part) + " AND state=" + sql(TaskState::blocked);
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::queued) + " WHERE " + held +
                 " AND y0 = (SELECT MIN(y0) FROM tasks WHERE " + held + ")",
             {job, frame, job, frame});
}

int64_t held_rounds_dropped(SqliteDb& db, const std::string& job, int64_t frame) {
  return run(db,
             "DELETE FROM tasks WHERE job_id=? AND frame=? AND kind=" + sql(TaskKind::learn_part) +
                 " AND state=" + sql(TaskState::blocked),
             {job, frame});
}

int64_t tasks_requeued(SqliteDb& db, const std::string& job, int64_t frame, TaskKind kind, TaskState to) {
  if (to != TaskState::queued && to != TaskState::blocked) throw std::logic_error("tasks_requeued: to " + sql(to));
  const std::string these = "job_id=? AND frame=? AND kind=" + sql(kind) + " AND state IN " + kTaskEnded;
  db.query("DELETE FROM task_failures WHERE task_id IN (SELECT id FROM tasks WHERE " + these + ")", {job, frame});
  return run(db, "UPDATE tasks SET state=?, lease_id=NULL, worker_id=NULL, progress=0 WHERE " + these,
             {to_text(to), job, frame});
}

int64_t held_rounds_restored(SqliteDb& db, const std::string& job, int64_t frame, int64_t first_held_round) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::blocked) +
                 ", lease_id=NULL, worker_id=NULL WHERE job_id=? AND frame=? AND kind=" + sql(TaskKind::learn_part) +
                 " AND state=" + sql(TaskState::canceled) +
                 " AND y0 >= ? AND NOT EXISTS (SELECT 1 FROM tasks o WHERE o.job_id=tasks.job_id AND "
                 "o.frame=tasks.frame AND o.kind=" +
                 sql(TaskKind::learn_part) + " AND o.y0=tasks.y0 AND o.state IN " +
                 sql_set({TaskState::done, TaskState::failed}) + ")",
             {job, frame, first_held_round});
}

int64_t worker_leases_returned(SqliteDb& db, const std::string& worker) {
  return run(db,
             "UPDATE tasks SET state=" + sql(TaskState::queued) +
                 ", lease_id=NULL, worker_id=NULL WHERE worker_id=? AND state=" + sql(TaskState::leased),
             {worker});
}

}  // namespace envgrid::transition

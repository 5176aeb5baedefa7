// The farm's state machine against an in-memory SQLite: every transition moves exactly its from-states,
// and the store's operations (lease, heartbeat, complete, fail, cancel, requeue, expiry) answer and move
// the states as server/job_store.h says.
#include <gtest/gtest.h>

#include "server/farm_transitions.h"
#include "server/job_store.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
using json = nlohmann::json;

namespace {

template <class State>
std::vector<State> all_states(State last) {
  std::vector<State> out;
  for (int i = 0; i <= int(last); ++i) out.push_back(State(i));
  return out;
}

// One job, one frame, one task in a fresh schema: each transition is tried from every state.
struct OneOfEach {
  SqliteDb db{":memory:"};
  OneOfEach() {
    create_farm_schema(db);
    db.query("INSERT INTO jobs(id, seq, state, request) VALUES('j', 1, 'queued', '{}')");
    db.query("INSERT INTO frames(job_id, frame, ord, learn_frame, state) VALUES('j', 0, 0, 0, 'active')");
    db.query(
        "INSERT INTO tasks(id, job_id, frame, kind, ord, state, worker_id, lease_expires) "
        "VALUES('t', 'j', 0, 'tile', 0, 'queued', 'w', 0)");
  }
  std::string state_of(const char* table, const char* where) {
    auto rows = db.query(std::string("SELECT state FROM ") + table + " WHERE " + where);
    return rows.empty() ? "(none)" : SqliteDb::as_text(rows[0][0]);
  }
};

// Runs `move` with the row in each state of its kind; it must move the row (to `to`) from exactly `legal`.
template <class State>
void expect_moves_only_from(const char* table, const char* where, State last, std::vector<State> legal, State to,
                            const std::function<int64_t(SqliteDb&)>& move, const char* name) {
  for (State from : all_states(last)) {
    OneOfEach f;
    f.db.query(std::string("UPDATE ") + table + " SET state=? WHERE " + where, {std::string(to_text(from))});
    const bool allowed = std::find(legal.begin(), legal.end(), from) != legal.end();
    EXPECT_EQ(move(f.db), allowed ? 1 : 0) << name << " from " << to_text(from);
    EXPECT_EQ(f.state_of(table, where), allowed ? to_text(to) : to_text(from)) << name << " from " << to_text(from);
  }
}

}  // namespace

TEST(FarmStates, TextRoundTripsAndUnknownTextIsRefused) {
  for (JobState s : all_states(JobState::canceled)) EXPECT_EQ(job_state_from_text(to_text(s)), s);
  for (FrameState s : all_states(FrameState::canceled)) EXPECT_EQ(frame_state_from_text(to_text(s)), s);
  for (TaskState s : all_states(TaskState::canceled)) EXPECT_EQ(task_state_from_text(to_text(s)), s);
  for (TaskKind k : all_states(TaskKind::learn)) EXPECT_EQ(task_kind_from_text(to_text(k)), k);
  EXPECT_THROW(job_state_from_text("paused"), std::runtime_error);
  EXPECT_THROW(task_state_from_text("Done"), std::runtime_error);
  EXPECT_EQ(sql_set({TaskState::blocked, TaskState::done}), "('blocked','done')");
}

TEST(FarmTransitions, JobsMoveOnlyFromTheirStates) {
  using S = JobState;
  const std::vector<S> open = {S::queued, S::learning, S::rendering, S::assembling};
  const std::vector<S> working = {S::queued, S::learning, S::rendering};
  expect_moves_only_from<S>(
      "jobs", "id='j'", S::canceled, open, S::completed,
      [](SqliteDb& db) { return transition::job_completed(db, "j", 1); }, "job_completed");
  expect_moves_only_from<S>(
      "jobs", "id='j'", S::canceled, open, S::failed,
      [](SqliteDb& db) { return transition::job_failed(db, "j", 1, "why"); }, "job_failed");
  expect_moves_only_from<S>(
      "jobs", "id='j'", S::canceled, open, S::canceled,
      [](SqliteDb& db) { return transition::job_canceled(db, "j", 1); }, "job_canceled");
  expect_moves_only_from<S>(
      "jobs", "id='j'", S::canceled, working, S::assembling,
      [](SqliteDb& db) { return transition::job_to_assembling(db, "j"); }, "job_to_assembling");
  // job_progressed to the state it is in "moves" too (the row is rewritten): tried from the others.
  expect_moves_only_from<S>(
      "jobs", "id='j'", S::canceled, working, S::rendering,
      [](SqliteDb& db) { return transition::job_progressed(db, "j", S::rendering); }, "job_progressed");
  expect_moves_only_from<S>(
      "jobs", "id='j'", S::canceled, {S::queued, S::learning, S::rendering, S::assembling, S::completed, S::failed},
      S::queued, [](SqliteDb& db) { return transition::job_requeued(db, "j"); }, "job_requeued");
  OneOfEach f;
  EXPECT_THROW(transition::job_progressed(f.db, "j", S::completed), std::logic_error);
}

TEST(FarmTransitions, FramesMoveOnlyFromTheirStates) {
  using S = FrameState;
  const char* w = "job_id='j' AND frame=0";
  expect_moves_only_from<S>(
      "frames", w, S::canceled, {S::active}, S::assembling,
      [](SqliteDb& db) { return transition::frame_to_assembling(db, "j", 0); }, "frame_to_assembling");
  expect_moves_only_from<S>(
      "frames", w, S::canceled, {S::assembling}, S::completed,
      [](SqliteDb& db) { return transition::frame_completed(db, "j", 0, "img", 1); }, "frame_completed");
  expect_moves_only_from<S>(
      "frames", w, S::canceled, {S::assembling}, S::active,
      [](SqliteDb& db) { return transition::frame_assembly_failed(db, "j", 0); }, "frame_assembly_failed");
  expect_moves_only_from<S>(
      "frames", w, S::canceled, {S::active}, S::failed,
      [](SqliteDb& db) { return transition::frames_failed_with(db, "j", 0, "why"); }, "frames_failed_with");
  expect_moves_only_from<S>(
      "frames", w, S::canceled, {S::active, S::assembling}, S::failed,
      [](SqliteDb& db) { return transition::frames_all_failed(db, "j", "why"); }, "frames_all_failed");
  expect_moves_only_from<S>(
      "frames", w, S::canceled, {S::active, S::assembling}, S::canceled,
      [](SqliteDb& db) { return transition::frames_all_canceled(db, "j"); }, "frames_all_canceled");
  expect_moves_only_from<S>(
      "frames", w, S::canceled, {S::failed}, S::active,
      [](SqliteDb& db) { return transition::frame_requeued(db, "j", 0); }, "frame_requeued");
}

TEST(FarmTransitions, TasksMoveOnlyFromTheirStates) {
  using S = TaskState;
  const char* w = "id='t'";
  // The row's worker is 'w': a lease it holds is renewed, another worker's is refused.
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::queued, S::leased}, S::leased,
      [](SqliteDb& db) { return transition::task_leased(db, "t", "l", "w", 9); }, "task_leased by its holder");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::queued}, S::leased,
      [](SqliteDb& db) { return transition::task_leased(db, "t", "l", "other", 9); }, "task_leased by another worker");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::leased}, S::queued, [](SqliteDb& db) { return transition::leases_expired(db, 1); },
      "leases_expired");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::blocked, S::queued, S::leased, S::failed}, S::done,
      [](SqliteDb& db) { return transition::task_done(db, "t", "r", "w", 1, 1, 1); }, "task_done");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::leased}, S::queued,
      [](SqliteDb& db) { return transition::task_attempt_failed(db, "t"); }, "task_attempt_failed");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::leased}, S::failed, [](SqliteDb& db) { return transition::task_failed(db, "t"); },
      "task_failed");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::blocked, S::queued, S::leased}, S::canceled,
      [](SqliteDb& db) { return transition::tasks_all_canceled(db, "j"); }, "tasks_all_canceled");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::blocked}, S::queued,
      [](SqliteDb& db) { return transition::tiles_released(db, "j", 0); }, "tiles_released");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::failed, S::canceled}, S::blocked,
      [](SqliteDb& db) { return transition::tasks_requeued(db, "j", 0, TaskKind::tile, S::blocked); },
      "tasks_requeued");
  expect_moves_only_from<S>(
      "tasks", w, S::canceled, {S::leased}, S::queued,
      [](SqliteDb& db) { return transition::worker_leases_returned(db, "w"); }, "worker_leases_returned");
  OneOfEach f;
  EXPECT_THROW(transition::tasks_requeued(f.db, "j", 0, TaskKind::tile, S::done), std::logic_error);
}

namespace {

// A job of a few tiles with no prepass (classic sampler, brute GI): its tiles are queued at once.
JobRequest small_job(int tiles_across) {
  json j = envgrid::test::minimal_job_json();
  j.update({{"sampler", "classic"}, {"gi", "brute"}, {"width", 16 * tiles_across}, {"height", 16}, {"bucket", 16}});
  return job_request_from_json(j);
}

std::string no_objection(TaskKind, const json&, const PixelRect&, const PathRange&, const std::string&) { return ""; }
const std::string kResult(64, 'c');

struct Store {
  LeasePolicy policy;
  std::unique_ptr<JobStore> store;
  explicit Store(double lease_seconds = 60) {
    policy.lease_seconds = lease_seconds;
    store = std::make_unique<JobStore>(":memory:", policy);
  }
  std::string job_state(const std::string& id) { return (*store->job_json(id))["state"]; }
  std::string task_state(const std::string& job, const std::string& task) {
    const json tasks = (*store->tasks_json(job, std::nullopt))["tasks"];
    for (const auto& t : tasks)
      if (t["id"] == task) return t["state"];
    return "(none)";
  }
};

}  // namespace

TEST(JobStoreStates, AJobRunsFromQueuedToCompleted) {
  Store s;
  const std::string job = s.store->create_job(small_job(2), {"key"});
  const std::string w = s.store->register_worker("w", 1);
  EXPECT_EQ(s.job_state(job), "queued");
  for (int i = 0; i < 2; ++i) {
    auto t = s.store->lease(w);
    ASSERT_TRUE(t);
    EXPECT_EQ(t->kind, TaskKind::tile);
    EXPECT_EQ(s.job_state(job), "rendering");
    EXPECT_EQ(s.store->heartbeat(t->task_id, w, t->lease_id, 0.5), StoreStatus::ok);
    auto c = s.store->complete(t->task_id, w, t->lease_id, kResult, 1, 1, no_objection);
    EXPECT_EQ(c.status, StoreStatus::ok);
    EXPECT_EQ(c.job_ready_to_assemble, i == 1 ? job : "");
  }
  EXPECT_FALSE(s.store->lease(w));
  EXPECT_EQ(s.job_state(job), "assembling");
  EXPECT_EQ(s.store->frames_to_assemble().size(), 1u);
  s.store->set_assembled(job, 0, std::string(64, 'e'), 0.25);
  EXPECT_EQ(s.job_state(job), "completed");
  EXPECT_EQ((*s.store->job_json(job))["frames"][0]["estimated_rel_mse"], 0.25);  // what the EXR says
  EXPECT_EQ((*s.store->job_json(job))["estimated_rel_mse"], 0.25);
  // An ended job refuses what only a running one allows, and may be deleted.
  EXPECT_EQ(s.store->cancel_job(job), StoreStatus::conflict);
  EXPECT_EQ(s.store->set_paused(job, true), StoreStatus::conflict);
  EXPECT_EQ(s.store->delete_job(job), StoreStatus::ok);
  EXPECT_EQ(s.store->delete_job(job), StoreStatus::not_found);
}

TEST(JobStoreStates, WrongLeasesAndUnknownTasksAreRefused) {
  Store s;
  const std::string job = s.store->create_job(small_job(1), {"key"});
  const std::string w = s.store->register_worker("w", 1);
  auto t = s.store->lease(w);
  ASSERT_TRUE(t);
  EXPECT_EQ(s.store->heartbeat("no-such-task", w, t->lease_id, 0), StoreStatus::not_found);
  EXPECT_EQ(s.store->heartbeat(t->task_id, w, "another-lease", 0), StoreStatus::conflict);
  EXPECT_EQ(s.store->heartbeat(t->task_id, "another-worker", t->lease_id, 0), StoreStatus::conflict);
  EXPECT_EQ(s.store->fail(t->task_id, w, "another-lease", "x"), StoreStatus::conflict);
  EXPECT_EQ(s.store->fail("no-such-task", w, t->lease_id, "x"), StoreStatus::not_found);
  EXPECT_EQ(s.store->delete_job(job), StoreStatus::conflict);  // not ended
  EXPECT_EQ(s.store->complete("no-such-task", w, t->lease_id, kResult, 1, 1, no_objection).status,
            StoreStatus::not_found);
  auto refused = s.store->complete(t->task_id, w, t->lease_id, kResult, 1, 1,
                                   [](TaskKind, const json&, const PixelRect&, const PathRange&, const std::string&) {
                                     return std::string("wrong size");
                                   });
  EXPECT_EQ(refused.status, StoreStatus::refused);
  EXPECT_EQ(s.task_state(job, t->task_id), "leased");
  // Done once; the same result again is a duplicate, another result a conflict (nondeterminism).
  EXPECT_EQ(s.store->complete(t->task_id, w, t->lease_id, kResult, 1, 1, no_objection).status, StoreStatus::ok);
  EXPECT_EQ(s.store->complete(t->task_id, w, t->lease_id, kResult, 1, 1, no_objection).status, StoreStatus::ok);
  EXPECT_EQ(s.store->complete(t->task_id, w, t->lease_id, std::string(64, 'f'), 1, 1, no_objection).status,
            StoreStatus::conflict);
  EXPECT_EQ(s.store->heartbeat(t->task_id, w, t->lease_id, 0), StoreStatus::conflict);
}

TEST(JobStoreStates, AnExpiredLeaseGoesBackToTheQueueAndItsLateResultCounts) {
  Store s(-1);  // every lease has expired by the next request
  const std::string job = s.store->create_job(small_job(1), {"key"});
  const std::string a = s.store->register_worker("a", 1), b = s.store->register_worker("b", 1);
  auto first = s.store->lease(a);
  ASSERT_TRUE(first);
  EXPECT_EQ(s.store->expire_leases(), 1);
  EXPECT_EQ(s.task_state(job, first->task_id), "queued");
  EXPECT_EQ(s.store->heartbeat(first->task_id, a, first->lease_id, 0), StoreStatus::conflict);
  auto second = s.store->lease(b);
  ASSERT_TRUE(second);
  EXPECT_EQ(second->task_id, first->task_id);
  EXPECT_NE(second->lease_id, first->lease_id);
  // A's result arrives late: the result is deterministic, so it finishes the task.
  EXPECT_EQ(s.store->complete(first->task_id, a, first->lease_id, kResult, 1, 1, no_objection).status, StoreStatus::ok);
  EXPECT_EQ(s.task_state(job, first->task_id), "done");
  EXPECT_EQ(s.store->metrics()["counters"]["lease_expiries"], 1);
}

TEST(JobStoreStates, FailuresOnThreeWorkersFailTheJobAndRequeueRevivesIt) {
  Store s;
  const std::string job = s.store->create_job(small_job(1), {"key"});
  std::vector<std::string> workers;
  for (int i = 0; i < 4; ++i) workers.push_back(s.store->register_worker("w" + std::to_string(i), 1));
  std::string task;
  for (int i = 0; i < 3; ++i) {
    auto t = s.store->lease(workers[i]);
    ASSERT_TRUE(t) << i;
    task = t->task_id;
    EXPECT_EQ(s.store->fail(t->task_id, workers[i], t->lease_id, "crash"), StoreStatus::ok);
    EXPECT_EQ(s.task_state(job, task), i < 2 ? "queued" : "failed");
    // A worker that failed the task is not given it again.
    EXPECT_FALSE(s.store->lease(workers[i]));
  }
  EXPECT_EQ(s.job_state(job), "failed");
  EXPECT_FALSE(s.store->lease(workers[3]));
  int64_t requeued = 0;
  EXPECT_EQ(s.store->requeue_failed(job, &requeued), StoreStatus::ok);
  EXPECT_EQ(requeued, 1);
  EXPECT_EQ(s.job_state(job), "queued");
  EXPECT_EQ(s.task_state(job, task), "queued");
  // Its failure history is forgotten: the first worker may take it again.
  auto t = s.store->lease(workers[0]);
  ASSERT_TRUE(t);
  EXPECT_EQ(s.store->complete(t->task_id, workers[0], t->lease_id, kResult, 1, 1, no_objection).status,
            StoreStatus::ok);
  s.store->set_assembled(job, 0, std::string(64, 'e'), 0.25);
  EXPECT_EQ(s.job_state(job), "completed");
}

TEST(JobStoreStates, CancelDuringALeaseEndsTheTaskAndRefusesItsResult) {
  Store s;
  const std::string job = s.store->create_job(small_job(2), {"key"});
  const std::string w = s.store->register_worker("w", 1);
  auto t = s.store->lease(w);
  ASSERT_TRUE(t);
  EXPECT_EQ(s.store->cancel_job(job), StoreStatus::ok);
  EXPECT_EQ(s.job_state(job), "canceled");
  EXPECT_EQ(s.task_state(job, t->task_id), "canceled");
  EXPECT_EQ(s.store->heartbeat(t->task_id, w, t->lease_id, 0.5), StoreStatus::gone);
  EXPECT_EQ(s.store->complete(t->task_id, w, t->lease_id, kResult, 1, 1, no_objection).status, StoreStatus::gone);
  EXPECT_FALSE(s.store->lease(w));
  EXPECT_EQ(s.store->cancel_job(job), StoreStatus::conflict);
  int64_t requeued = 0;
  EXPECT_EQ(s.store->requeue_failed(job, &requeued), StoreStatus::conflict);
}

TEST(JobStoreStates, APausedJobLeasesNothingUntilResumed) {
  Store s;
  const std::string job = s.store->create_job(small_job(1), {"key"});
  const std::string w = s.store->register_worker("w", 1);
  EXPECT_EQ(s.store->set_paused(job, true), StoreStatus::ok);
  EXPECT_FALSE(s.store->lease(w));
  EXPECT_EQ(s.store->set_paused(job, false), StoreStatus::ok);
  EXPECT_TRUE(s.store->lease(w));
  EXPECT_EQ(s.store->set_paused("job-none", true), StoreStatus::not_found);
}

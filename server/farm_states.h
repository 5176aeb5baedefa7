// The farm's states as types: jobs, frames and tasks, and task kinds, with the one conversion to and
// from the text the database and the API carry. Transitions between them: server/farm_transitions.h.
//
// Job:   queued -> learning -> rendering -> assembling -> completed;  any -> failed | canceled
// Frame: active -> assembling -> completed;  active -> failed | canceled;  failed -> active (requeue)
// Task:  blocked -> queued -> leased -> done;  leased -> queued (expiry, a worker's failure);
//        leased -> failed;  blocked | queued | leased -> canceled;  failed | canceled -> queued | blocked
#pragma once
#include <initializer_list>
#include <string>

namespace envgrid {

enum class JobState { queued, learning, rendering, assembling, completed, failed, canceled };
enum class FrameState { active, assembling, completed, failed, canceled };
enum class TaskState { blocked, queued, leased, done, failed, canceled };
// A tile of the image, a part of a frame's learning (a range of prepass paths), or the merge of the parts.
enum class TaskKind { tile, learn_part, learn };

const char* to_text(JobState s);
const char* to_text(FrameState s);
const char* to_text(TaskState s);
const char* to_text(TaskKind k);
// Throw std::runtime_error naming the text when it is no state of the kind (a database from elsewhere).
JobState job_state_from_text(const std::string& text);
FrameState frame_state_from_text(const std::string& text);
TaskState task_state_from_text(const std::string& text);
TaskKind task_kind_from_text(const std::string& text);

// Every state, in the order above (metrics list them all, zeros included).
inline constexpr JobState kJobStates[] = {JobState::queued,     JobState::learning,  JobState::rendering,
                                          JobState::assembling, JobState::completed, JobState::failed,
                                          JobState::canceled};
inline constexpr TaskState kTaskStates[] = {TaskState::blocked, TaskState::queued, TaskState::leased,
                                            TaskState::done,    TaskState::failed, TaskState::canceled};

// A job in one of these takes no more work (and may be deleted).
inline bool job_ended(JobState s) {
  return s == JobState::completed || s == JobState::failed || s == JobState::canceled;
}
// Leasing hands out tasks of jobs in these.
inline bool job_takes_work(JobState s) {
  return s == JobState::queued || s == JobState::learning || s == JobState::rendering;
}

// SQL text for the store's statements: 'done', and ('blocked','queued','leased').
// (Appended piece by piece: GCC 12 warns falsely of overlapping copies for a chain of operator+.)
template <class State>
std::string sql(State s) {
  std::string out = "'";
  out.append(to_text(s)).append("'");
  return out;
}
template <class State>
std::string sql_set(std::initializer_list<State> states) {
  std::string out = "(";
  for (State s : states) out.append(out.size() > 1 ? "," : "").append(sql(s));
  return out.append(")");
}

// The job states that take work, as job_takes_work says, in SQL: one list for the store and its transitions.
inline const std::string kSqlJobsTakingWork = sql_set({JobState::queued, JobState::learning, JobState::rendering});

}  // namespace envgrid

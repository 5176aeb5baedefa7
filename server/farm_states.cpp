#include "server/farm_states.h"

#include <stdexcept>

namespace envgrid {

namespace {
template <class State, size_t N>
State from_text(const char* const (&names)[N], const std::string& text, const char* what) {
  for (size_t i = 0; i < N; ++i)
    if (text == names[i]) return State(i);
  throw std::runtime_error(std::string("database: '") + text + "' is not a " + what);
}
constexpr const char* kJobNames[] = {"queued",    "learning", "rendering", "assembling",
                                     "completed", "failed",   "canceled"};
constexpr const char* kFrameNames[] = {"active", "assembling", "completed", "failed", "canceled"};
constexpr const char* kTaskNames[] = {"blocked", "queued", "leased", "done", "failed", "canceled"};
constexpr const char* kKindNames[] = {"tile", "learn_part", "learn"};
}  // namespace

const char* to_text(JobState s) { return kJobNames[int(s)]; }
const char* to_text(FrameState s) { return kFrameNames[int(s)]; }
const char* to_text(TaskState s) { return kTaskNames[int(s)]; }
const char* to_text(TaskKind k) { return kKindNames[int(k)]; }

JobState job_state_from_text(const std::string& t) { return from_text<JobState>(kJobNames, t, "job state"); }
FrameState frame_state_from_text(const std::string& t) { return from_text<FrameState>(kFrameNames, t, "frame state"); }
TaskState task_state_from_text(const std::string& t) { return from_text<TaskState>(kTaskNames, t, "task state"); }
TaskKind task_kind_from_text(const std::string& t) { return from_text<TaskKind>(kKindNames, t, "task kind"); }

}  // namespace envgrid

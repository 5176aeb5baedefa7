// The dashboard's live feed (GET /v1/events): the job list and the workers, rebuilt from the store at
// most every `rebuild_seconds` however many browsers follow it. A stream gets the whole state once,
// then only what changed since its last event (rows whose JSON changed, ids that went away), so a
// browser on a store of 1,000 jobs is not sent the whole list every second.
#pragma once
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace envgrid {

class EventFeed {
 public:
  // Each source returns a JSON array of objects with a string "id", in display order.
  using Source = std::function<nlohmann::json()>;
  using Clock = std::function<double()>;  // seconds; steady (tests pass their own)
  // `ignored_worker_field` changes on every rebuild (a worker's age): it does not make a worker row
  // "changed"; the page ages the value it has. Rebuilds are at least `rebuild_seconds` apart, and at
  // least kRebuildCostFactor times the last rebuild's duration apart, so a store too large to list twice
  // a second costs the server at most 1/kRebuildCostFactor of a core while browsers follow it.
  EventFeed(Source jobs, Source workers, double rebuild_seconds = 0.5,
            std::string ignored_worker_field = "seconds_since_seen", Clock clock = {});

  // The SSE event for a stream that has seen the feed up to version *seen (0: nothing yet):
  //   event: state    data: {"version", "jobs", "workers"}                 (the whole state)
  //   event: changes  data: {"version", "jobs", "workers", "removed_jobs", "removed_workers"}
  // or "" when nothing changed since *seen. Advances *seen.
  std::string next_event(uint64_t* seen);

  // How many removals are remembered; a stream further behind gets the whole state again.
  static constexpr size_t kRemovalsKept = 4096;
  static constexpr double kRebuildCostFactor = 5;

 private:
  struct Row {
    std::string id, text, compared;  // text: the row's JSON; compared: without the ignored field
    uint64_t changed = 0;            // the version in which it last changed
  };
  struct Collection {
    std::vector<Row> rows;                              // display order
    std::deque<std::pair<uint64_t, std::string>> gone;  // (version, id) of removed rows
    uint64_t forgotten = 0;                             // removals up to this version are no longer kept
  };
  void rebuild_if_due();
  bool update(Collection& c, const nlohmann::json& list, const std::string& ignored);
  static std::string rows_array(const Collection& c, uint64_t after);
  static std::string removed_array(const Collection& c, uint64_t after);

  Source jobs_source_, workers_source_;
  double rebuild_seconds_;
  std::string ignored_worker_field_;
  Clock clock_;
  std::mutex mutex_;
  double next_build_at_ = -1e300;
  uint64_t version_ = 1;  // 0 is a stream's "nothing seen yet"
  Collection jobs_, workers_;
};

}  // namespace envgrid

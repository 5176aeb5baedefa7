#include "server/event_feed.h"

#include <algorithm>
#include <chrono>
#include <unordered_map>

namespace envgrid {
using nlohmann::json;

namespace {
double steady_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

EventFeed::EventFeed(Source jobs, Source workers, double rebuild_seconds, std::string ignored_worker_field, Clock clock)
    : jobs_source_(std::move(jobs)),
      workers_source_(std::move(workers)),
      rebuild_seconds_(rebuild_seconds),
      ignored_worker_field_(std::move(ignored_worker_field)),
      clock_(clock ? std::move(clock) : Clock(steady_seconds)) {}

bool EventFeed::update(Collection& c, const json& list, const std::string& ignored) {
  std::unordered_map<std::string, const Row*> before;
  for (const Row& r : c.rows) before.emplace(r.id, &r);
  const uint64_t next = version_ + 1;
  bool changed = false;
  std::vector<Row> rows;
  rows.reserve(list.size());
  for (const json& item : list) {
    Row r;
    r.id = item.value("id", std::string());
    r.text = item.dump();
    if (!ignored.empty() && item.contains(ignored)) {
      json copy = item;
      copy.erase(ignored);
      r.compared = copy.dump();
    } else {
      r.compared = r.text;
    }
    auto it = before.find(r.id);
    if (it != before.end() && it->second->compared == r.compared) {
      r.changed = it->second->changed;
    } else {
      r.changed = next;
      changed = true;
    }
    if (it != before.end()) before.erase(it);
    rows.push_back(std::move(r));
  }
  // What is left in `before` went away (a deleted job, a removed worker).
  for (const Row& r : c.rows) {
    if (!before.count(r.id)) continue;
    c.gone.emplace_back(next, r.id);
    changed = true;
  }
  while (c.gone.size() > kRemovalsKept) {
    c.forgotten = c.gone.front().first;
    c.gone.pop_front();
  }
  c.rows = std::move(rows);
  return changed;
}

void EventFeed::rebuild_if_due() {
  const double start = clock_();
  if (start < next_build_at_) return;
  const bool jobs_changed = update(jobs_, jobs_source_(), "");
  const bool workers_changed = update(workers_, workers_source_(), ignored_worker_field_);
  if (jobs_changed || workers_changed) ++version_;
  const double took = clock_() - start;
  next_build_at_ = start + std::max(rebuild_seconds_, kRebuildCostFactor * took);
}

std::string EventFeed::rows_array(const Collection& c, uint64_t after) {
  std::string out = "[";
  for (const Row& r : c.rows) {
    if (r.changed <= after) continue;
    if (out.size() > 1) out += ',';
    out += r.text;
  }
  return out + "]";
}

std::string EventFeed::removed_array(const Collection& c, uint64_t after) {
  json ids = json::array();
  for (const auto& [version, id] : c.gone)
    if (version > after) ids.push_back(id);
  return ids.dump();
}

std::string EventFeed::next_event(uint64_t* seen) {
  std::lock_guard<std::mutex> lock(mutex_);
  rebuild_if_due();
  const std::string version = std::to_string(version_);
  const bool whole = *seen == 0 || *seen < jobs_.forgotten || *seen < workers_.forgotten || *seen > version_;
  std::string event;
  if (whole) {
    event = "event: state\ndata: {\"version\":" + version + ",\"jobs\":" + rows_array(jobs_, 0) +
            ",\"workers\":" + rows_array(workers_, 0) + "}\n\n";
  } else if (*seen < version_) {
    event = "event: changes\ndata: {\"version\":" + version + ",\"jobs\":" + rows_array(jobs_, *seen) +
            ",\"workers\":" + rows_array(workers_, *seen) + ",\"removed_jobs\":" + removed_array(jobs_, *seen) +
            ",\"removed_workers\":" + removed_array(workers_, *seen) + "}\n\n";
  }
  *seen = version_;
  return event;
}

}  // namespace envgrid

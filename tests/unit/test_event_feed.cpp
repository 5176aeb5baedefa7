// The dashboard's feed: the whole state once, then exactly the rows that changed and the ids that
// went away, per stream.
#include <gtest/gtest.h>

#include "server/event_feed.h"

namespace envgrid {
namespace {
using nlohmann::json;

struct Parsed {
  std::string name;
  json data;
};

Parsed parse(const std::string& event) {
  Parsed p;
  const std::string head = "event: ", data = "\ndata: ";
  EXPECT_EQ(event.rfind(head, 0), 0u) << event;
  const size_t at = event.find(data);
  p.name = event.substr(head.size(), at - head.size());
  p.data = json::parse(event.substr(at + data.size()));
  EXPECT_EQ(event.substr(event.size() - 2), "\n\n");
  return p;
}

std::vector<std::string> ids(const json& rows) {
  std::vector<std::string> out;
  for (const auto& r : rows) out.push_back(r["id"]);
  return out;
}

struct Store {
  json jobs = json::array(), workers = json::array();
  EventFeed feed{[this] { return jobs; }, [this] { return workers; }, 0.0};
};

TEST(EventFeed, WholeStateThenOnlyWhatChanged) {
  Store s;
  s.jobs = {{{"id", "a"}, {"state", "queued"}}, {{"id", "b"}, {"state", "queued"}}};
  s.workers = {{{"id", "w1"}, {"seconds_since_seen", 0.5}, {"tasks_done", 0}}};
  uint64_t seen = 0;
  Parsed first = parse(s.feed.next_event(&seen));
  EXPECT_EQ(first.name, "state");
  EXPECT_EQ(ids(first.data["jobs"]), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(ids(first.data["workers"]), (std::vector<std::string>{"w1"}));
  EXPECT_EQ(first.data["version"], seen);

  // Nothing changed but a worker's age: nothing to send.
  s.workers[0]["seconds_since_seen"] = 1.5;
  EXPECT_EQ(s.feed.next_event(&seen), "");

  // One job changes, one is new, one worker finishes a task.
  s.jobs[1]["state"] = "rendering";
  s.jobs.push_back({{"id", "c"}, {"state", "queued"}});
  s.workers[0]["tasks_done"] = 1;
  Parsed second = parse(s.feed.next_event(&seen));
  EXPECT_EQ(second.name, "changes");
  EXPECT_EQ(ids(second.data["jobs"]), (std::vector<std::string>{"b", "c"}));
  EXPECT_EQ(second.data["jobs"][0]["state"], "rendering");
  EXPECT_EQ(ids(second.data["workers"]), (std::vector<std::string>{"w1"}));
  EXPECT_EQ(second.data["workers"][0]["seconds_since_seen"], 1.5);  // the value now, when it is sent
  EXPECT_TRUE(second.data["removed_jobs"].empty());

  // A job deleted and a worker removed.
  s.jobs.erase(s.jobs.begin());
  s.workers = json::array();
  Parsed third = parse(s.feed.next_event(&seen));
  EXPECT_TRUE(third.data["jobs"].empty());
  EXPECT_EQ(third.data["removed_jobs"], json({"a"}));
  EXPECT_EQ(third.data["removed_workers"], json({"w1"}));
  EXPECT_EQ(s.feed.next_event(&seen), "");
}

TEST(EventFeed, EachStreamGetsWhatItHasNotSeen) {
  Store s;
  s.jobs = {{{"id", "a"}, {"n", 0}}, {{"id", "b"}, {"n", 0}}};
  uint64_t early = 0, late = 0;
  EXPECT_EQ(parse(s.feed.next_event(&early)).name, "state");
  s.jobs[0]["n"] = 1;
  EXPECT_EQ(ids(parse(s.feed.next_event(&early)).data["jobs"]), (std::vector<std::string>{"a"}));
  s.jobs[1]["n"] = 1;
  // A stream that starts now gets everything as it is; the early one only b, then both are level.
  Parsed joined = parse(s.feed.next_event(&late));
  EXPECT_EQ(joined.name, "state");
  EXPECT_EQ(joined.data["jobs"][0]["n"], 1);
  EXPECT_EQ(joined.data["jobs"][1]["n"], 1);
  EXPECT_EQ(ids(parse(s.feed.next_event(&early)).data["jobs"]), (std::vector<std::string>{"b"}));
  EXPECT_EQ(early, late);
  s.jobs[0]["n"] = 2;
  // A stream that misses several rebuilds gets every row changed in any of them, once.
  uint64_t behind = late;
  EXPECT_NE(s.feed.next_event(&late), "");
  s.jobs[1]["n"] = 2;
  EXPECT_NE(s.feed.next_event(&late), "");
  EXPECT_EQ(ids(parse(s.feed.next_event(&behind)).data["jobs"]), (std::vector<std::string>{"a", "b"}));
}

TEST(EventFeed, AStreamTooFarBehindGetsTheWholeStateAgain) {
  Store s;
  s.jobs = json::array();
  uint64_t behind = 0, current = 0;
  s.jobs.push_back({{"id", "keep"}});
  s.feed.next_event(&behind);
  // More removals than are kept, one per rebuild.
  for (size_t i = 0; i < EventFeed::kRemovalsKept + 2; ++i) {
    s.jobs.push_back({{"id", std::to_string(i)}});
    s.feed.next_event(&current);
    s.jobs.erase(s.jobs.end() - 1);
    s.feed.next_event(&current);
  }
  Parsed again = parse(s.feed.next_event(&behind));
  EXPECT_EQ(again.name, "state");
  EXPECT_EQ(ids(again.data["jobs"]), (std::vector<std::string>{"keep"}));
  // A stream that kept up is told only of the last removal it has not seen: none.
  EXPECT_EQ(s.feed.next_event(&current), "");
}

}  // namespace
}  // namespace envgrid

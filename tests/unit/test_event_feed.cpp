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

// A store whose clock moves only when a stream asks (10 s each time), so every event rebuilds.
struct Store {
  json jobs = json::array(), workers = json::array();
  double now = 0;
  EventFeed feed{[this] { return jobs; }, [this] { return workers; }, 0.5, "seconds_since_seen",
                 [this] { return now; }};
  std::string next_event(uint64_t* seen) {
    now += 10;
    return feed.next_event(seen);
  }
};

TEST(EventFeed, WholeStateThenOnlyWhatChanged) {
  Store s;
  s.jobs = {{{"id", "a"}, {"state", "queued"}}, {{"id", "b"}, {"state", "queued"}}};
  s.workers = {{{"id", "w1"}, {"seconds_since_seen", 0.5}, {"tasks_done", 0}}};
  uint64_t seen = 0;
  Parsed first = parse(s.next_event(&seen));
  EXPECT_EQ(first.name, "state");
  EXPECT_EQ(ids(first.data["jobs"]), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(ids(first.data["workers"]), (std::vector<std::string>{"w1"}));
  EXPECT_EQ(first.data["version"], seen);

  // Nothing changed but a worker's age: nothing to send.
  s.workers[0]["seconds_since_seen"] = 1.5;
  EXPECT_EQ(s.next_event(&seen), "");

  // One job changes, one is new, one worker finishes a task.
  s.jobs[1]["state"] = "rendering";
  s.jobs.push_back({{"id", "c"}, {"state", "queued"}});
  s.workers[0]["tasks_done"] = 1;
  Parsed second = parse(s.next_event(&seen));
  EXPECT_EQ(second.name, "changes");
  EXPECT_EQ(ids(second.data["jobs"]), (std::vector<std::string>{"b", "c"}));
  EXPECT_EQ(second.data["jobs"][0]["state"], "rendering");
  EXPECT_EQ(ids(second.data["workers"]), (std::vector<std::string>{"w1"}));
  EXPECT_EQ(second.data["workers"][0]["seconds_since_seen"], 1.5);  // the value now, when it is sent
  EXPECT_TRUE(second.data["removed_jobs"].empty());

  // A job deleted and a worker removed.
  s.jobs.erase(s.jobs.begin());
  s.workers = json::array();
  Parsed third = parse(s.next_event(&seen));
  EXPECT_TRUE(third.data["jobs"].empty());
  EXPECT_EQ(third.data["removed_jobs"], json({"a"}));
  EXPECT_EQ(third.data["removed_workers"], json({"w1"}));
  EXPECT_EQ(s.next_event(&seen), "");
}

TEST(EventFeed, EachStreamGetsWhatItHasNotSeen) {
  Store s;
  s.jobs = {{{"id", "a"}, {"n", 0}}, {{"id", "b"}, {"n", 0}}};
  uint64_t early = 0, late = 0;
  EXPECT_EQ(parse(s.next_event(&early)).name, "state");
  s.jobs[0]["n"] = 1;
  EXPECT_EQ(ids(parse(s.next_event(&early)).data["jobs"]), (std::vector<std::string>{"a"}));
  s.jobs[1]["n"] = 1;
  // A stream that starts now gets everything as it is; the early one only b, then both are level.
  Parsed joined = parse(s.next_event(&late));
  EXPECT_EQ(joined.name, "state");
  EXPECT_EQ(joined.data["jobs"][0]["n"], 1);
  EXPECT_EQ(joined.data["jobs"][1]["n"], 1);
  EXPECT_EQ(ids(parse(s.next_event(&early)).data["jobs"]), (std::vector<std::string>{"b"}));
  EXPECT_EQ(early, late);
  s.jobs[0]["n"] = 2;
  // A stream that misses several rebuilds gets every row changed in any of them, once.
  uint64_t behind = late;
  EXPECT_NE(s.next_event(&late), "");
  s.jobs[1]["n"] = 2;
  EXPECT_NE(s.next_event(&late), "");
  EXPECT_EQ(ids(parse(s.next_event(&behind)).data["jobs"]), (std::vector<std::string>{"a", "b"}));
}

TEST(EventFeed, AStreamTooFarBehindGetsTheWholeStateAgain) {
  Store s;
  s.jobs = json::array();
  uint64_t behind = 0, current = 0;
  s.jobs.push_back({{"id", "keep"}});
  s.next_event(&behind);
  // More removals than are kept, one per rebuild.
  for (size_t i = 0; i < EventFeed::kRemovalsKept + 2; ++i) {
    s.jobs.push_back({{"id", std::to_string(i)}});
    s.next_event(&current);
    s.jobs.erase(s.jobs.end() - 1);
    s.next_event(&current);
  }
  Parsed again = parse(s.next_event(&behind));
  EXPECT_EQ(again.name, "state");
  EXPECT_EQ(ids(again.data["jobs"]), (std::vector<std::string>{"keep"}));
  // A stream that kept up is told only of the last removal it has not seen: none.
  EXPECT_EQ(s.next_event(&current), "");
}

TEST(EventFeed, ALargeStoreIsListedAtMostAFifthOfTheTime) {
  // A listing that takes 2 s (a huge store): the next one waits 5 x 2 s, however often streams ask; a
  // quick one waits the half second.
  double now = 0, listing_seconds = 2;
  int listings = 0;
  json jobs = {{{"id", "a"}, {"n", 0}}};
  EventFeed feed{[&] {
                   ++listings;
                   now += listing_seconds;
                   return jobs;
                 },
                 [] { return json::array(); }, 0.5, "seconds_since_seen", [&] { return now; }};
  uint64_t seen = 0;
  EXPECT_EQ(parse(feed.next_event(&seen)).name, "state");
  EXPECT_EQ(listings, 1);
  jobs[0]["n"] = 1;
  for (int k = 0; k < 7; ++k) {  // asked every second: t = 3 to 9, all before 0 + 5 x 2
    now += 1;
    EXPECT_EQ(feed.next_event(&seen), "") << k;
  }
  EXPECT_EQ(listings, 1);
  now += 1;  // t = 10: due
  EXPECT_EQ(ids(parse(feed.next_event(&seen)).data["jobs"]), (std::vector<std::string>{"a"}));
  EXPECT_EQ(listings, 2);
  listing_seconds = 0.01;  // the store became small: rebuilt every half second again
  now += 10;
  feed.next_event(&seen);
  const int before = listings;
  for (int k = 0; k < 4; ++k) {
    now += 0.5;
    feed.next_event(&seen);
  }
  EXPECT_EQ(listings, before + 4);
}

}  // namespace
}  // namespace envgrid

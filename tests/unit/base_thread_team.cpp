// A ThreadTeam runs job after job over the same chunks as parallel_for_chunks, every item
// exactly once, and its helpers run at the real-time priority asked for when it is granted.
#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>

#include <atomic>
#include <vector>

#include "base/thread_team.hpp"

namespace tidal {
namespace {

using Ranges = std::vector<std::pair<std::size_t, std::size_t>>;

Ranges parallel_for_ranges(std::size_t count, unsigned threads) {
  Ranges ranges(chunk_count(count, threads));
  parallel_for_chunks(count, threads, [&](std::size_t chunk, std::size_t begin, std::size_t end) {
    ranges[chunk] = {begin, end};
  });
  return ranges;
}

TEST(ThreadTeam, RunsManyJobsOverTheChunksOfParallelFor) {
  for (unsigned threads : {1u, 2u, 3u, 5u}) {
    ThreadTeam team(threads);
    ASSERT_EQ(team.threads(), threads);
    // Counts below the team's size too: some helpers then sit a job out.
    for (int job = 0; job < 3000; ++job) {
      const std::size_t count = std::size_t(job % 7) * 3 + (job % 2);
      std::vector<std::atomic<int>> visits(count);
      Ranges ranges(chunk_count(count, threads));
      team.for_chunks(count, [&](std::size_t chunk, std::size_t begin, std::size_t end) {
        ranges[chunk] = {begin, end};
        for (std::size_t n = begin; n < end; ++n) ++visits[n];
      });
      for (std::size_t n = 0; n < count; ++n)
        ASSERT_EQ(visits[n], 1) << threads << " threads, job " << job << ", item " << n;
      ASSERT_EQ(ranges, parallel_for_ranges(count, threads)) << threads << " threads";
    }
  }
}

TEST(ThreadTeam, ChunkZeroRunsOnTheCallingThread) {
  ThreadTeam team(2);
  std::thread::id chunk_zero, chunk_one;
  team.for_chunks(100, [&](std::size_t chunk, std::size_t, std::size_t) {
    (chunk == 0 ? chunk_zero : chunk_one) = std::this_thread::get_id();
  });
  EXPECT_EQ(chunk_zero, std::this_thread::get_id());
  EXPECT_NE(chunk_one, std::this_thread::get_id());
  EXPECT_NE(chunk_one, std::thread::id());
}

TEST(ThreadTeam, HelpersRunAtTheGrantedRealtimePriority) {
  ThreadTeam team({.threads = 2, .realtime_priority = 7});
  int policy = -1;
  sched_param param{};
  team.for_chunks(2, [&](std::size_t chunk, std::size_t, std::size_t) {
    if (chunk == 1) pthread_getschedparam(pthread_self(), &policy, &param);
  });
  if (team.realtime_problem().empty()) {
    EXPECT_EQ(policy, SCHED_FIFO);
    EXPECT_EQ(param.sched_priority, 7);
  } else {  // not permitted here: said so, and the team still works at normal priority
    EXPECT_NE(team.realtime_problem().find("SCHED_FIFO priority 7 refused"), std::string::npos)
        << team.realtime_problem();
    EXPECT_EQ(policy, SCHED_OTHER);
  }
}

}  // namespace
}  // namespace tidal

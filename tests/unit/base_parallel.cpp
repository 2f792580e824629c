// parallel_for splits work into ordered, disjoint chunks that cover everything exactly once.
#include <gtest/gtest.h>

#include <atomic>
#include <vector>

#include "base/parallel.hpp"

namespace tidal {
namespace {

TEST(ParallelFor, CoversEveryItemOnceInOrderedChunks) {
  for (std::size_t count : {0u, 1u, 2u, 5u, 1000u})
    for (unsigned threads : {0u, 1u, 2u, 3u, 8u}) {
      std::vector<std::atomic<int>> visits(count);
      std::vector<std::pair<std::size_t, std::size_t>> ranges(chunk_count(count, threads));
      parallel_for_chunks(count, threads,
                          [&](std::size_t chunk, std::size_t begin, std::size_t end) {
                            ranges[chunk] = {begin, end};
                            for (std::size_t n = begin; n < end; ++n) ++visits[n];
                          });
      for (std::size_t n = 0; n < count; ++n) ASSERT_EQ(visits[n], 1) << count << " " << threads;
      std::size_t next = 0;
      for (const auto& [begin, end] : ranges) {
        EXPECT_EQ(begin, next);
        next = end;
      }
      EXPECT_EQ(next, count);
    }
}

}  // namespace
}  // namespace tidal

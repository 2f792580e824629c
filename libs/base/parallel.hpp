// Splitting voxel loops over a few threads. The reference machine has 2 cores, so this is
// deliberately small: contiguous chunks, one per thread, the calling thread taking one itself.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <thread>

namespace tidal {

// More threads than this are never started (no machine Tidal runs on has more cores to give).
inline constexpr unsigned kMaxThreads = 64;

// The threads to use when a caller asks for 0: one per core, at least one.
inline unsigned default_threads() {
  return std::max(1u, std::thread::hardware_concurrency());
}

// How many chunks parallel_for_chunks splits `count` items into on `threads` threads.
inline std::size_t chunk_count(std::size_t count, unsigned threads) {
  if (threads == 0) threads = default_threads();
  return std::max<std::size_t>(1, std::min<std::size_t>({threads, kMaxThreads, count}));
}

// Calls body(chunk, begin, end) for chunk = 0 .. chunk_count() - 1 on disjoint, contiguous,
// ordered ranges that cover [0, count), each on its own thread (0: default_threads()), and
// returns when all are done. A caller keeps one partial result per chunk and merges them in
// chunk order, so results do not depend on timing. If a thread cannot be started, its chunk
// runs on the calling thread: slower, still complete. `body` must not throw.
template <typename Body>
void parallel_for_chunks(std::size_t count, unsigned threads, Body&& body) {
  const std::size_t chunks = chunk_count(count, threads);
  auto chunk_begin = [&](std::size_t c) { return count * c / chunks; };
  if (chunks == 1) {
    body(std::size_t{0}, std::size_t{0}, count);
    return;
  }
  std::array<std::thread, kMaxThreads> helpers;  // no container allocation on the way
  for (std::size_t c = 1; c < chunks; ++c) {
    const std::size_t begin = chunk_begin(c), end = chunk_begin(c + 1);
    try {
      helpers[c] = std::thread([&body, c, begin, end] { body(c, begin, end); });
    } catch (...) {  // std::system_error or std::bad_alloc: do it here instead
      body(c, begin, end);
    }
  }
  body(std::size_t{0}, std::size_t{0}, chunk_begin(1));
  for (std::thread& helper : helpers)
    if (helper.joinable()) helper.join();
}

// The same without the chunk index: body(begin, end).
template <typename Body>
void parallel_for(std::size_t count, unsigned threads, Body&& body) {
  parallel_for_chunks(count, threads, [&body](std::size_t, std::size_t begin, std::size_t end) {
    body(begin, end);
  });
}

}  // namespace tidal

// A fixed team of threads for a hot loop that runs many times a second (the model service
// evaluates a field per surrogate sample): the threads are started once and sleep on a futex
// between jobs, so a job costs a wake-up (~10 µs), not a thread start (~50–100 µs per thread),
// and a station can give the team real-time priority once.
//
// Work is split exactly as parallel_for_chunks splits it (same chunks for the same count and
// thread count), so results do not depend on which runs them. One thread at a time may call
// for_chunks; the team is neither copyable nor movable.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

#include "base/parallel.hpp"

namespace tidal {

struct ThreadTeamOptions {
  unsigned threads = 0;       // in all, the calling thread included (0: one per core)
  int realtime_priority = 0;  // 1..99: SCHED_FIFO for the team's threads; 0: normal
};

class ThreadTeam {
 public:
  // Starts threads − 1 helpers (fewer if the system refuses: the caller then does their work).
  // Never throws for want of threads or of real-time permission: see realtime_problem().
  explicit ThreadTeam(const ThreadTeamOptions& options = {});
  explicit ThreadTeam(unsigned threads) : ThreadTeam(ThreadTeamOptions{threads, 0}) {}
  ~ThreadTeam();
  ThreadTeam(const ThreadTeam&) = delete;
  ThreadTeam& operator=(const ThreadTeam&) = delete;

  unsigned threads() const { return threads_; }
  // Empty when the asked real-time priority was granted to every helper (or none was asked);
  // otherwise why not (e.g. "sched_setscheduler: Operation not permitted").
  const std::string& realtime_problem() const { return realtime_problem_; }

  // Calls body(chunk, begin, end) for the chunks parallel_for_chunks(count, threads()) makes,
  // chunk 0 on the calling thread, and returns when all are done. `body` must not throw.
  // Allocates nothing.
  template <typename Body>
  void for_chunks(std::size_t count, Body&& body) {
    auto call = [](void* context, std::size_t chunk, std::size_t begin, std::size_t end) {
      (*static_cast<Body*>(context))(chunk, begin, end);
    };
    run(count, call, &body);
  }

 private:
  using Job = void (*)(void*, std::size_t chunk, std::size_t begin, std::size_t end);
  void run(std::size_t count, Job job, void* context);
  void helper_loop(std::size_t chunk);

  unsigned threads_ = 1;
  std::string realtime_problem_;
  std::vector<std::thread> helpers_;
  // The job being run: written before `generation_` is bumped, read after it is seen.
  Job job_ = nullptr;
  void* context_ = nullptr;
  std::size_t count_ = 0, chunks_ = 1;
  std::atomic<std::uint32_t> generation_{0};  // bumped per job; helpers wait on it
  std::atomic<std::uint32_t> pending_{0};     // helpers not yet done with it; the caller waits
  std::atomic<bool> stopping_{false};
  std::atomic<unsigned> started_{0};    // helpers that have tried their priority
  std::atomic<int> realtime_error_{0};  // errno of a helper refused its priority
};

// Gives the calling thread SCHED_FIFO at `priority` (1..99). Empty on success, else why not.
std::string set_realtime_priority(int priority);

// Whether SCHED_FIFO at `priority` would be granted, tried on a throwaway thread so that the
// caller's own scheduling stays as it is. Empty when it would, else why not.
std::string realtime_priority_refused(int priority);

}  // namespace tidal

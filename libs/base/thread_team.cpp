#include "base/thread_team.hpp"

#include <fmt/format.h>
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <string>
#include <thread>

namespace tidal {
namespace {

// Before sleeping, a thread polls this many times: a field every 20 ms leaves the team asleep
// between jobs, but inside a job the caller's chunk and the helpers' finish within microseconds
// of each other, and a futex round trip would cost more than the spin.
constexpr int kSpinsBeforeSleeping = 2000;

std::size_t chunk_begin(std::size_t count, std::size_t chunks, std::size_t chunk) {
  return count * chunk / chunks;  // as parallel_for_chunks
}

std::string realtime_problem_text(int priority, int error) {
  return fmt::format("SCHED_FIFO priority {} refused: {}{}", priority, std::strerror(error),
                     error == EPERM ? " (run as root, or give the user an rtprio limit in "
                                      "/etc/security/limits.conf)"
                                    : "");
}

}  // namespace

std::string set_realtime_priority(int priority) {
  sched_param param{};
  param.sched_priority = priority;
  const int error = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  return error == 0 ? std::string() : realtime_problem_text(priority, error);
}

std::string realtime_priority_refused(int priority) {
  std::string problem;
  std::thread probe([&problem, priority] { problem = set_realtime_priority(priority); });
  probe.join();
  return problem;
}

ThreadTeam::ThreadTeam(const ThreadTeamOptions& options) {
  const unsigned wanted =
      std::min(options.threads == 0 ? default_threads() : options.threads, kMaxThreads);
  const int priority = options.realtime_priority;
  helpers_.reserve(wanted - 1);
  for (unsigned chunk = 1; chunk < wanted; ++chunk) {
    try {
      helpers_.emplace_back([this, chunk, priority] {
        if (priority > 0) {
          sched_param param{};
          param.sched_priority = priority;
          if (const int error = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param))
            realtime_error_ = error;
        }
        started_.fetch_add(1);
        started_.notify_all();
        helper_loop(chunk);
      });
    } catch (...) {  // std::system_error: a smaller team still does all the work
      break;
    }
  }
  threads_ = unsigned(helpers_.size()) + 1;
  // Wait until every helper has tried its priority, so realtime_problem() is final.
  for (unsigned seen = started_.load(); seen < helpers_.size(); seen = started_.load())
    started_.wait(seen);
  if (const int error = realtime_error_.load(); error != 0)
    realtime_problem_ = realtime_problem_text(priority, error);
}

ThreadTeam::~ThreadTeam() {
  stopping_ = true;
  generation_.fetch_add(1);
  generation_.notify_all();
  for (std::thread& helper : helpers_) helper.join();
}

void ThreadTeam::run(std::size_t count, Job job, void* context) {
  const std::size_t chunks = chunk_count(count, threads_);
  if (chunks == 1) {
    job(context, 0, 0, count);
    return;
  }
  job_ = job;
  context_ = context;
  count_ = count;
  chunks_ = chunks;
  // Every helper answers, also those with no chunk this time: none may still be reading
  // count_ and chunks_ when the next job writes them.
  pending_.store(std::uint32_t(helpers_.size()));
  generation_.fetch_add(1, std::memory_order_release);
  generation_.notify_all();
  job(context, 0, 0, chunk_begin(count, chunks, 1));
  for (int spin = 0; pending_.load(std::memory_order_acquire) != 0; ++spin) {
    if (spin < kSpinsBeforeSleeping) continue;
    if (const std::uint32_t left = pending_.load(std::memory_order_acquire); left != 0)
      pending_.wait(left, std::memory_order_acquire);
  }
}

void ThreadTeam::helper_loop(std::size_t chunk) {
  std::uint32_t seen = 0;  // no job can have started: the constructor waits for us
  for (;;) {
    for (int spin = 0; generation_.load(std::memory_order_acquire) == seen; ++spin)
      if (spin >= kSpinsBeforeSleeping) generation_.wait(seen, std::memory_order_acquire);
    seen = generation_.load(std::memory_order_acquire);
    if (stopping_.load()) return;
    if (chunk < chunks_)
      job_(context_, chunk, chunk_begin(count_, chunks_, chunk),
           chunk_begin(count_, chunks_, chunk + 1));
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) pending_.notify_one();
  }
}

}  // namespace tidal

// Futex on a 32-bit word in shared memory (not FUTEX_PRIVATE: the waker is another process).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>

namespace tidal::bus {

// Sleeps while `word` holds `expected`, at most `timeout`. Returns false on timeout.
// Spurious returns are possible; callers re-check their condition.
bool futex_wait(std::atomic<std::uint32_t>& word, std::uint32_t expected,
                std::chrono::nanoseconds timeout);
void futex_wake_all(std::atomic<std::uint32_t>& word);

}  // namespace tidal::bus

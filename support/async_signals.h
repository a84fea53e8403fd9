#pragma once
// The asynchronous signals on which the output writer removes what it has half written
// (reports/write_outputs.cpp installs its handlers for them). A helper thread blocks them, so
// that they reach the thread that writes the outputs: the figure threads (reports/) and the
// worker pool's threads (synthesis/worker_pool.cpp). One list for both, so that they cannot
// drift apart.

#include <pthread.h>
#include <signal.h>

namespace ccs {

inline constexpr int kAsyncSignals[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT};

/// kAsyncSignals as a set, for pthread_sigmask().
[[nodiscard]] inline sigset_t async_signal_set() noexcept {
  sigset_t set;
  ::sigemptyset(&set);
  for (int sig : kAsyncSignals) ::sigaddset(&set, sig);
  return set;
}

/// Blocks kAsyncSignals on the calling thread for the guard's lifetime and then restores its
/// mask: threads created meanwhile inherit the block from their first instruction (the worker
/// pool's and the figures' threads, which leave these signals to the thread that writes).
class AsyncSignalsBlockedHere {
 public:
  AsyncSignalsBlockedHere() noexcept {
    const sigset_t block = async_signal_set();
    ::pthread_sigmask(SIG_BLOCK, &block, &old_);
  }
  ~AsyncSignalsBlockedHere() { ::pthread_sigmask(SIG_SETMASK, &old_, nullptr); }
  AsyncSignalsBlockedHere(const AsyncSignalsBlockedHere&) = delete;
  AsyncSignalsBlockedHere& operator=(const AsyncSignalsBlockedHere&) = delete;

 private:
  sigset_t old_;
};

}  // namespace ccs

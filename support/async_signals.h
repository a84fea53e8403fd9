#pragma once
// The asynchronous signals on which the output writer removes what it has half written
// (reports/write_outputs.cpp installs its handlers for them). A helper thread blocks them, so
// that they reach the thread that writes the outputs: the figure threads (reports/) and the
// worker pool's threads (synthesis/worker_pool.cpp). One list for both, so that they cannot
// drift apart.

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

}  // namespace ccs

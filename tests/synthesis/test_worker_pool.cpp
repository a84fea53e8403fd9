// synthesis_detail::for_each_index_parallel on the process's worker pool
// (synthesis/worker_pool.cpp): every index once, the lowest index's exception, the same threads
// call after call, no asynchronous signal on a worker, and no deadlock where the pool cannot serve
// (a nested call, two callers at once, a forked child).

#include <pthread.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include "synthesis/design.h"
#include "synthesis/detail/parallel.h"
#include "tests/common/sanitizers.h"

using ccs::synthesis_detail::for_each_index_parallel;

namespace {

void short_work() { std::this_thread::sleep_for(std::chrono::microseconds(200)); }

// For the tests that need the work shared: the calling thread's tasks wait (up to 10 s) until
// another thread has taken an index, so that on a loaded host the caller cannot take them all
// before a woken worker runs. `others` counts the indices taken by other threads.
void wait_for_another(std::thread::id caller, std::atomic<int>& others) {
  if (std::this_thread::get_id() != caller) {
    ++others;
    return;
  }
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (others.load() == 0 && std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::microseconds(50));
}

bool two_cores() { return std::thread::hardware_concurrency() >= 2; }

}  // namespace

TEST_CASE("worker pool: every index runs exactly once, for any count") {
  for (const std::size_t n :
       {std::size_t{0}, std::size_t{1}, std::size_t{2}, std::size_t{3}, std::size_t{1000}}) {
    std::vector<std::atomic<int>> runs(n);
    for_each_index_parallel(n, [&](std::size_t i) { ++runs[i]; });
    for (std::size_t i = 0; i < n; ++i) CHECK(runs[i].load() == 1);
  }
}

TEST_CASE("worker pool: the lowest index's exception is rethrown after every index has run") {
  std::atomic<int> ran{0};
  try {
    for_each_index_parallel(64, [&](std::size_t i) {
      ++ran;
      short_work();
      if (i == 40) throw std::runtime_error("forty");
      if (i == 17) throw std::logic_error("seventeen");
    });
    FAIL("no exception");
  } catch (const std::logic_error& e) {
    CHECK(std::string(e.what()) == "seventeen");
  }
  CHECK(ran.load() == 64);
  // The pool is free again afterwards.
  std::atomic<int> again{0};
  for_each_index_parallel(8, [&](std::size_t) { ++again; });
  CHECK(again.load() == 8);
}

TEST_CASE("worker pool: successive calls run on the same threads, not new ones") {
  if (!two_cores()) {
    WARN("one core: no worker threads, nothing to check");
    return;
  }
  ccs::start_worker_threads();
  // Kernel thread ids: unlike std::thread::id (a pthread_t, reused with a cached stack), a new
  // thread gets a new one. Threads started per call would give every call its own.
  const std::thread::id caller = std::this_thread::get_id();
  const pid_t caller_tid = ::gettid();
  std::set<pid_t> all;
  for (int call = 0; call < 3; ++call) {
    std::mutex m;
    std::set<pid_t> ids;
    std::atomic<int> others{0};
    for_each_index_parallel(64, [&](std::size_t) {
      wait_for_another(caller, others);
      short_work();
      const std::lock_guard<std::mutex> lock(m);
      if (::gettid() != caller_tid) ids.insert(::gettid());
    });
    REQUIRE_FALSE(ids.empty());  // the work was shared
    all.insert(ids.begin(), ids.end());
  }
  CHECK(all.size() <= std::thread::hardware_concurrency() - 1);
}

TEST_CASE("worker pool: the workers take no SIGINT, SIGTERM, SIGHUP or SIGQUIT") {
  if (!two_cores()) {
    WARN("one core: no worker threads, nothing to check");
    return;
  }
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<int> on_workers{0}, unblocked{0};
  for_each_index_parallel(64, [&](std::size_t) {
    wait_for_another(caller, on_workers);
    short_work();
    if (std::this_thread::get_id() == caller) return;
    sigset_t mask;
    ::pthread_sigmask(SIG_BLOCK, nullptr, &mask);
    for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT})
      if (!::sigismember(&mask, sig)) ++unblocked;
  });
  REQUIRE(on_workers.load() > 0);
  CHECK(unblocked.load() == 0);
  // The caller's own mask is untouched by the pool's creation.
  sigset_t mine;
  ::pthread_sigmask(SIG_BLOCK, nullptr, &mine);
  CHECK_FALSE(::sigismember(&mine, SIGINT));
}

TEST_CASE("worker pool: a nested call and two callers at once complete with every index") {
  ::alarm(60);  // a broken busy check hangs instead of failing: end the test process then
  // Nested: the inner calls find the pool busy and share their work with threads of their own.
  std::vector<std::atomic<int>> inner(16 * 16);
  for_each_index_parallel(16, [&](std::size_t i) {
    for_each_index_parallel(16, [&](std::size_t j) { ++inner[i * 16 + j]; });
  });
  for (const auto& c : inner) CHECK(c.load() == 1);

  // Two callers at once: one is served by the pool, the other by threads of its own.
  std::vector<std::atomic<int>> a(500), b(500);
  std::thread other([&] {
    for_each_index_parallel(a.size(), [&](std::size_t i) {
      if (i % 50 == 0) short_work();
      ++a[i];
    });
  });
  for_each_index_parallel(b.size(), [&](std::size_t i) {
    if (i % 50 == 0) short_work();
    ++b[i];
  });
  other.join();
  for (std::size_t i = 0; i < a.size(); ++i) {
    CHECK(a[i].load() == 1);
    CHECK(b[i].load() == 1);
  }
  ::alarm(0);
}

TEST_CASE(
    "worker pool: a forked child, which has none of the pool's threads, still runs every "
    "index") {
  if (ccs_test::kUnderThreadSanitizer) {
    WARN("ThreadSanitizer does not support new threads in the child of a multi-threaded fork");
    return;
  }
  ccs::start_worker_threads();
  for_each_index_parallel(4, [](std::size_t) {});  // the pool exists and has served
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    // Without the fork check this waits for workers that do not exist; alarm() ends a hang.
    ::alarm(20);
    std::vector<std::atomic<int>> runs(100);
    for_each_index_parallel(runs.size(), [&](std::size_t i) { ++runs[i]; });
    for (const auto& r : runs)
      if (r.load() != 1) ::_exit(1);
    ::_exit(0);
  }
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}

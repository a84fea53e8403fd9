// support/heap_pages.h: a program's threads get their malloc arena backed by a huge page, and
// only when the program opted in. Each case runs in a forked child, so that the opt-in (a
// process-wide malloc setting) stays out of the test process.

#include <catch2/catch.hpp>

#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "support/heap_pages.h"

namespace {

// The AnonHugePages (kB) of the mapping of this process that contains `address`, -1 if none.
long anon_huge_kb_at(const void* address) {
  const auto a = reinterpret_cast<std::uintptr_t>(address);
  std::ifstream smaps("/proc/self/smaps");
  std::string line;
  bool inside = false;
  while (std::getline(smaps, line)) {
    std::uintptr_t lo = 0, hi = 0;
    char dash = 0;
    std::istringstream head(line);
    if (head >> std::hex >> lo >> dash >> hi && dash == '-') {
      inside = lo <= a && a < hi;
      continue;
    }
    if (inside && line.rfind("AnonHugePages:", 0) == 0) return std::stol(line.substr(14));
  }
  return -1;
}

// Whether this kernel collapses an anonymous 2 MB extent into a huge page on request
// (transparent huge pages not "never", Linux >= 6.1): else the property cannot be observed.
bool kernel_collapses_on_request() {
  const std::size_t two_mb = std::size_t{2} << 20;
  void* m = ::mmap(nullptr, 2 * two_mb, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) return false;
  const auto aligned = (reinterpret_cast<std::uintptr_t>(m) + two_mb - 1) & ~(two_mb - 1);
  auto* p = reinterpret_cast<char*>(aligned);
  p[0] = 1;
  const bool ok =
      ::madvise(p, two_mb, ccs::support_detail::kMadvCollapse) == 0 && anon_huge_kb_at(p) >= 2048;
  ::munmap(m, 2 * two_mb);
  return ok;
}

// Runs `child` in a forked child and returns its exit status (its return value).
template <class F>
int in_child(F child) {
  const pid_t pid = ::fork();
  if (pid == 0) ::_exit(child());
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 100;
}

// In a new thread: calls back_thread_heap_with_huge_page(), allocates, and returns the huge
// kB under that allocation (the thread's arena).
long huge_kb_of_new_threads_arena() {
  long kb = -2;
  std::thread t([&kb] {
    ccs::back_thread_heap_with_huge_page();
    void* p = std::malloc(1000);
    kb = anon_huge_kb_at(p);
    std::free(p);
  });
  t.join();
  return kb;
}

}  // namespace

TEST_CASE("heap pages: an opted-in program's new thread has its arena backed by a huge page") {
  if (!kernel_collapses_on_request()) {
    WARN("this kernel does not collapse anonymous memory into huge pages on request: skipped");
    return;
  }
  const int status = in_child([] {
    if (!ccs::use_huge_page_heaps()) return 3;
    const long kb = huge_kb_of_new_threads_arena();
    return kb >= 2048 ? 0 : kb < 0 ? 2 : 1;
  });
  if (status == 3) {
    WARN("malloc refused the top pad (not glibc's malloc, e.g. a sanitizer's): skipped");
    return;
  }
  CHECK(status == 0);  // 1: the arena has no huge page; 2: no mapping found
}

TEST_CASE("heap pages: without the program's opt-in a thread's arena keeps the C library's pages") {
  if (!kernel_collapses_on_request()) {
    WARN("this kernel does not collapse anonymous memory into huge pages on request: skipped");
    return;
  }
  const int status = in_child([] {
    const long kb = huge_kb_of_new_threads_arena();
    return kb == 0 ? 0 : kb < 0 ? 2 : 1;
  });
  CHECK(status == 0);  // 1: a huge page there without the opt-in; 2: no mapping found
}

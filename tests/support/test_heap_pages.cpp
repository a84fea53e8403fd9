// support/heap_pages.h: a program's threads get their malloc arena backed by a huge page, and
// its main thread its heap's growth, only when the program opted in; malloc stays intact. Each case
// runs in a forked child, so that the opt-in (a process-wide malloc setting) stays out of the test
// process.

#include <catch2/catch.hpp>

#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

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

// Whether huge pages can be observed here: the administrator lets programs ask for them
// (transparent_hugepage/enabled "always" or "madvise"), the build's malloc is glibc's, and the
// kernel collapses an anonymous 2 MB extent into one on request (Linux >= 6.1).
bool huge_pages_observable() {
  if (ccs::support_detail::kSanitizerMalloc) return false;
  const std::uintptr_t page = ccs::support_detail::transparent_huge_page_size();
  if (page == 0) return false;
  void* m = ::mmap(nullptr, 2 * page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) return false;
  auto* p = reinterpret_cast<char*>((reinterpret_cast<std::uintptr_t>(m) + page - 1) & ~(page - 1));
  p[0] = 1;
  const bool ok = ::madvise(p, page, ccs::support_detail::kMadvCollapse) == 0 &&
                  anon_huge_kb_at(p) >= static_cast<long>(page / 1024);
  ::munmap(m, 2 * page);
  return ok;
}

// Runs `child` in a forked child and returns its exit status (its return value; 4 if it threw,
// 100 if it did not exit normally). A failed fork or wait fails the test.
template <class F>
int in_child(F child) {
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    int code = 4;
    try {
      code = child();
    } catch (...) {
    }
    ::_exit(code);  // never back into Catch2 in the child
  }
  int status = 0;
  pid_t waited = -1;
  do {
    waited = ::waitpid(pid, &status, 0);
  } while (waited < 0 && errno == EINTR);
  REQUIRE(waited == pid);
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

constexpr const char* kNotObservable =
    "no transparent huge pages to observe here (the administrator's mode, a sanitizer's malloc, "
    "or no MADV_COLLAPSE): skipped";

}  // namespace

TEST_CASE("heap pages: an opted-in program's new thread has its arena backed by a huge page") {
  if (!huge_pages_observable()) {
    WARN(kNotObservable);
    return;
  }
  // In madvise mode only the collapse gives the arena its huge page (without it the test fails:
  // checked); in "always" mode the 4 MB top pad alone lets the first fault take one. A collapse
  // can fail for a moment on a busy host (the kernel's own tests retry it): three threads, each
  // on the arena the one before left, before the property counts as false.
  const int status = in_child([] {
    if (!ccs::use_huge_page_heaps()) return 3;
    const long huge_kb =
        static_cast<long>(ccs::support_detail::transparent_huge_page_size() / 1024);
    long kb = -2;
    for (int attempt = 0; attempt < 3 && kb < huge_kb; ++attempt)
      kb = huge_kb_of_new_threads_arena();
    return kb >= huge_kb ? 0 : kb < 0 ? 2 : 1;
  });
  CHECK(status == 0);  // 1: the arena has no huge page; 2: no mapping found; 3: not opted in
}

TEST_CASE("heap pages: without the program's opt-in a thread's arena keeps the C library's pages") {
  if (!huge_pages_observable()) {
    WARN(kNotObservable);
    return;
  }
  const int status = in_child([] {
    const long kb = huge_kb_of_new_threads_arena();
    return kb == 0 ? 0 : kb < 0 ? 2 : 1;
  });
  CHECK(status == 0);  // 1: a huge page there without the opt-in; 2: no mapping found
}

// Grows malloc's own heap so that its top ends exactly on a huge-page boundary (the break there,
// contiguous with the heap: no sbrk of anyone else's since); in a forked child only, as it
// changes malloc's settings. With no top pad sysmalloc asks sbrk for the chunk size plus
// MINSIZE (32) less the old top, rounded up to 4 kB; a request that fits in the old top or a
// growth a page off (seen on a fresh heap) takes another attempt. False if it did not get there.
bool break_on_boundary_by_malloc(std::uintptr_t page) {
  if (::mallopt(M_TOP_PAD, 0) != 1 || ::mallopt(M_MMAP_THRESHOLD, 16 << 20) != 1 ||
      ::mallopt(M_TRIM_THRESHOLD, 64 << 20) != 1)
    return false;
  for (int attempt = 0; attempt < 8; ++attempt) {
    const auto brk = reinterpret_cast<std::uintptr_t>(::sbrk(0));
    const std::uintptr_t to_boundary = ((brk + page) & ~(page - 1)) - brk;
    const std::size_t chunk = to_boundary - 32 + ::mallinfo2().keepcost;
    void* volatile held = std::malloc(chunk - 24);  // a chunk is the request + 8, 16-aligned
    if (held == nullptr) return false;
    const auto now = reinterpret_cast<std::uintptr_t>(::sbrk(0));
    if (now % page == 0) return true;  // held: kept
    // Where it fitted in the old top it is kept (the next attempt sees the top used up); where
    // the heap grew a page too far it is given back.
    if (now != brk) std::free(held);
  }
  return false;
}

// In a forked child: trims the inherited heap (a test before may have left a large top, which the
// move's 64 blocks of 64 kB would not use up), with pre_align also puts malloc's break on a
// huge-page boundary (one run in 512 starts so), then opts in and returns 0 if the main thread's
// allocations reach a huge page. 1: no huge page under them; 3: not opted in; 4: no memory; 5: no
// extent advised; 6: never reached; 8: the break could not be put on the boundary.
int main_heap_on_huge_page(bool pre_align) {
  return in_child([pre_align] {
    (void)::malloc_trim(0);
    const std::uintptr_t page = ccs::support_detail::transparent_huge_page_size();
    if (pre_align && !break_on_boundary_by_malloc(page)) return 8;
    if (!ccs::use_huge_page_heaps()) return 3;
    const std::uintptr_t extent = ccs::support_detail::main_heap_extent.load();
    if (extent == 0 || extent % page != 0) return 5;
    // 16 kB blocks (below any mmap threshold) until one lies in the extent; 4096 are 64 MB.
    char* inside = nullptr;
    for (int i = 0; i < 4096 && inside == nullptr; ++i) {
      auto* b = static_cast<char*>(std::malloc(16 << 10));  // kept: the leftovers stay used
      if (b == nullptr) return 4;
      const auto ab = reinterpret_cast<std::uintptr_t>(b);
      if (ab >= extent && ab < extent + page) inside = b;
    }
    if (inside == nullptr) return 6;
    inside[0] = 1;
    return anon_huge_kb_at(inside) >= static_cast<long>(page / 1024) ? 0 : 1;
  });
}

TEST_CASE("heap pages: an opted-in program's main thread allocates on a huge page") {
  if (!huge_pages_observable()) {
    WARN(kNotObservable);
    return;
  }
  // The main heap (the program break) is moved to a huge-page boundary at the opt-in and its
  // first extent collapsed: the main thread's allocations reach that extent once the old top's
  // leftovers are used, and it is one huge page. Without the move (checked) there is no extent
  // (5), without the collapse no huge page (1). Both for a break off the boundary and for one on
  // it (which got nothing while the move went to the next boundary at or above the break: 2 of
  // 1500 runs of this test, found in review; checked). A collapse can fail for a moment on a
  // busy host: three children before the property counts as false.
  for (const bool pre_align : {false, true}) {
    int status = -1;
    for (int attempt = 0; attempt < 3 && status != 0; ++attempt)
      status = main_heap_on_huge_page(pre_align);
    INFO("break put on the boundary before the opt-in: " << pre_align);
    CHECK(status == 0);
  }
}

TEST_CASE("heap pages: after the main heap's move malloc keeps every block intact") {
  // The move hands malloc a break it did not set (glibc's "foreign sbrk"). A seeded mix of
  // allocations across the mmap threshold, reallocations, frees and trims, each block filled
  // with its own pattern and checked before it is freed: a corrupted heap fails a check or makes
  // glibc abort (status 100). It runs whether or not huge pages can be observed here.
  const bool observable = huge_pages_observable();
  const int status = in_child([observable] {
    (void)::malloc_trim(0);
    (void)ccs::use_huge_page_heaps();
    // Where huge pages can be observed the heap must have been moved, or this tests nothing new.
    if (observable && ccs::support_detail::main_heap_extent.load() == 0) return 7;
    std::uint64_t state = 0x9e3779b97f4a7c15ull;
    const auto next = [&state] {
      state ^= state << 13;
      state ^= state >> 7;
      state ^= state << 17;
      return state;
    };
    struct Block {
      unsigned char* p = nullptr;
      std::size_t n = 0;
      unsigned char fill = 0;
    };
    std::vector<Block> live(256);
    const auto intact = [](const Block& b) {
      for (std::size_t i = 0; i < b.n; ++i)
        if (b.p[i] != static_cast<unsigned char>(b.fill + i)) return false;
      return true;
    };
    for (int step = 0; step < 6000; ++step) {
      Block& b = live[next() % live.size()];
      if (b.p != nullptr && !intact(b)) return 1;
      const std::uint64_t r = next();
      // Mostly small, some across the 128 kB mmap threshold, a few of several MB.
      const std::size_t n = r % 64 == 0  ? (r >> 8) % (3 << 20)
                            : r % 8 == 0 ? (r >> 8) % (300 << 10)
                                         : (r >> 8) % 2000;
      if (r % 5 == 0 && b.p != nullptr) {
        auto* q = static_cast<unsigned char*>(std::realloc(b.p, n + 1));
        if (q == nullptr) return 4;
        b.p = q;  // the old contents up to min(old, new) are kept
        if (!intact({b.p, std::min(b.n, n + 1), b.fill})) return 2;
      } else {
        std::free(b.p);
        b.p = static_cast<unsigned char*>(std::malloc(n + 1));
        if (b.p == nullptr) return 4;
      }
      b.n = n + 1;
      b.fill = static_cast<unsigned char>(r >> 3);
      for (std::size_t i = 0; i < b.n; ++i) b.p[i] = static_cast<unsigned char>(b.fill + i);
      if (step % 997 == 0) (void)::malloc_trim(0);
    }
    for (Block& b : live) {
      if (b.p != nullptr && !intact(b)) return 1;
      std::free(b.p);
    }
    return 0;
  });
  // 1, 2: a block's contents changed; 4: out of memory; 7: the heap not moved; 100: glibc aborted
  CHECK(status == 0);
  if (!observable) WARN(kNotObservable);
}

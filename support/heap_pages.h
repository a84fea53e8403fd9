#pragma once
// Transparent huge pages for the heaps of a short program's threads (issue 8: the whole
// `synthesize` process is measured, and on its host a first touch of a page of anonymous memory
// costs about 10 us: BENCHMARKS.md, "Issue 8's process, eighth session").
//
// Why: glibc's malloc gives each thread its own arena, a fresh mapping that the thread then
// faults in page by page: about 330 faults in the paper's case, a tenth of its wall time. glibc
// can back its heaps with huge pages itself, but only through environment variables read at
// start-up (GLIBC_TUNABLES=glibc.malloc.hugetlb=1:glibc.malloc.top_pad=4194304: the top pad
// makes a new arena's heap at least one huge page, the size below which glibc does not advise
// it), which a program cannot set for itself. The two calls below do the same for the arenas
// from inside the program, with public interfaces: mallopt(M_TOP_PAD) so that a new arena
// starts with 4 MB of usable memory (glibc sizes a new heap as the request plus the top pad),
// and on each thread madvise(MADV_HUGEPAGE) on that memory and MADV_COLLAPSE of its first 2 MB
// (Linux >= 6.1), which gives the arena one huge page at once instead of hundreds of faults.
//
// Both are hints, and no result depends on them. They act only where the administrator lets
// programs ask for huge pages (transparent_hugepage/enabled "madvise" or "always", read once):
// MADV_COLLAPSE would otherwise override a "never". Under a sanitizer, whose allocator replaces
// malloc, nothing is done.
//
// Only programs opt in (use_huge_page_heaps() in main): a library user, e.g. the Python module,
// keeps the C library's defaults, and its threads call nothing.
//
// The main thread's heap is not an arena but the program break (brk), which starts wherever the
// program's data ends, not on a huge-page boundary, so that its first allocations fault page by
// page below the first boundary (about 100 of the paper's case's faults, ~1 ms on this host:
// BENCHMARKS.md, twenty-first session). use_huge_page_heaps() therefore also moves the break up
// to the next boundary with sbrk() and lets malloc grow its heap from there: glibc takes the
// moved break as a "foreign sbrk" (its sysmalloc() frees the old top, fenced, as a chunk and
// starts the new top at the break), so that the main heap's growth begins on a huge page, which
// is then asked for as for an arena (2 MB of memory at once). The skipped gap (up to 2 MB: the
// boundary is the next one strictly above the break) is never touched, so it takes no memory,
// but it counts against RLIMIT_DATA and in malloc's statistics (mallinfo2().arena) like any heap.

#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace ccs {

namespace support_detail {
// The huge page size (the kernel's PMD size, 2 MB on x86-64); 0 until the program opts in.
inline std::atomic<std::uintptr_t> heap_huge_page{0};
inline constexpr int kTopPad = 4 << 20;  // two of x86-64's huge pages, as in the tunables above
#ifdef MADV_COLLAPSE
inline constexpr int kMadvCollapse = MADV_COLLAPSE;
#else
inline constexpr int kMadvCollapse = 25;  // Linux 6.1's value; older kernels reject it (EINVAL)
#endif

// Whether this build's malloc is a sanitizer's (which may or may not honour mallopt).
inline constexpr bool kSanitizerMalloc =
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || \
    __has_feature(memory_sanitizer)
    true;
#else
    false;
#endif
#else
    false;
#endif

// The first line of a sysfs file, "" if it cannot be read.
inline void read_first_line(const char* path, char* buf, std::size_t size) {
  buf[0] = '\0';
  if (std::FILE* f = std::fopen(path, "r")) {
    if (std::fgets(buf, static_cast<int>(size), f) == nullptr) buf[0] = '\0';
    std::fclose(f);
  }
}

// The transparent huge page size programs may ask for, 0 if none: the administrator's mode
// "always" or "madvise" (not "never"), and the PMD size the kernel reports.
inline std::uintptr_t transparent_huge_page_size() {
  char line[128];
  read_first_line("/sys/kernel/mm/transparent_hugepage/enabled", line, sizeof line);
  if (std::strstr(line, "[always]") == nullptr && std::strstr(line, "[madvise]") == nullptr)
    return 0;
  read_first_line("/sys/kernel/mm/transparent_hugepage/hpage_pmd_size", line, sizeof line);
  const unsigned long long size = std::strtoull(line, nullptr, 10);
  // A power of two that the 4 MB top pad holds twice, else the arithmetic below does not apply.
  if (size < 4096 || (size & (size - 1)) != 0 || 2 * size > kTopPad) return 0;
  return static_cast<std::uintptr_t>(size);
}

// The huge-page extent the main heap's growth starts at (set by use_huge_page_heaps(); 0 if it
// was not moved), for the tests.
inline std::atomic<std::uintptr_t> main_heap_extent{0};

// The main heap's growth moved onto a huge page (see the top of this file). Called on the main
// thread before any other thread exists. Where a step does not go as expected (brk refused, the
// growth not where the break was, an old top larger than the blocks below) nothing is advised
// and a break already moved stays moved; malloc works the same either way.
inline void back_main_heap_with_huge_page(std::uintptr_t page) noexcept {
  const auto brk_now = [] { return reinterpret_cast<std::uintptr_t>(::sbrk(0)); };
  const std::uintptr_t c = brk_now();
  if (c == static_cast<std::uintptr_t>(-1)) return;
  // The next boundary strictly above the break, so that glibc always sees a moved break (with
  // the break already on a boundary, one run in 512, it would extend its old top in place and
  // the growth would begin below the boundary).
  const std::uintptr_t a = (c + page) & ~(page - 1);
  if (::sbrk(static_cast<std::intptr_t>(a - c)) == reinterpret_cast<void*>(-1)) return;
  // Blocks below any mmap threshold (its minimum is 128 kB) until one does not fit in the old
  // top and malloc moves the break: that block starts the new top at a. The old top is 60-130 kB
  // early in main() (it can be large only if the program freed much before); 64 blocks are 4 MB.
  constexpr std::size_t kBlock = 64 << 10;
  constexpr int kMaxBlocks = 64;
  void* blocks[kMaxBlocks] = {};
  void* grown = nullptr;
  for (int i = 0; i < kMaxBlocks && grown == nullptr; ++i) {
    blocks[i] = std::malloc(kBlock);
    if (blocks[i] == nullptr) break;
    if (brk_now() != a) grown = blocks[i];
  }
  const std::uintptr_t g = reinterpret_cast<std::uintptr_t>(grown);
  const std::uintptr_t end = brk_now();
  if (grown != nullptr && g >= a && g < a + page && end >= a + page) {
    (void)::madvise(reinterpret_cast<void*>(a), ((end - a) / page) * page, MADV_HUGEPAGE);
    (void)::madvise(reinterpret_cast<void*>(a), page, kMadvCollapse);
    main_heap_extent.store(a, std::memory_order_relaxed);
  }
  for (void* b : blocks) std::free(b);
}
}  // namespace support_detail

/// Opts the program in: sets malloc's top pad to 4 MB, moves the main heap's growth onto a huge
/// page (back_main_heap_with_huge_page) and lets back_thread_heap_with_huge_page() act. Setting
/// the top pad (like glibc.malloc.top_pad) also freezes malloc's mmap and trim thresholds at
/// their values then, which early in main() (no mmapped block freed yet) are the 128 kB
/// defaults, instead of letting them grow; the whole default spec, with its 200,000-tick runs,
/// takes the same CPU time either way (BENCHMARKS.md). Call once early in main(), before any
/// thread is started (synthesize: once its command line says the run designs). False, with nothing
/// changed, where the kernel lets programs ask for no huge pages, under a sanitizer, or where
/// malloc refuses the setting. Never throws.
inline bool use_huge_page_heaps() noexcept {
  using namespace support_detail;
  if (kSanitizerMalloc) return false;
  const std::uintptr_t page = transparent_huge_page_size();
  if (page == 0 || ::mallopt(M_TOP_PAD, kTopPad) != 1) return false;
  heap_huge_page.store(page, std::memory_order_relaxed);
  back_main_heap_with_huge_page(page);
  return true;
}

/// On a thread the program starts, as its first action: asks the kernel for a huge page under
/// the first huge-page extent of the thread's malloc arena (where its first allocation lands)
/// and marks the arena's first two extents (its first 4 MB, inside the top pad) for huge pages.
/// A new arena then costs the kernel up to two huge pages (4 MB) instead of page-by-page faults;
/// an arena reused from a thread that ended is already backed (the collapse is then a no-op).
/// MADV_COLLAPSE is synchronous: on a host whose memory is fragmented it may compact memory
/// first. Does nothing unless use_huge_page_heaps() returned true. Never throws; errors (no
/// MADV_COLLAPSE before Linux 6.1, a range that is not one mapping) are ignored.
inline void back_thread_heap_with_huge_page() noexcept {
  using namespace support_detail;
  const std::uintptr_t page = heap_huge_page.load(std::memory_order_relaxed);
  if (page == 0) return;
  void* probe = std::malloc(64);
  if (probe == nullptr) return;
  void* start = reinterpret_cast<void*>(reinterpret_cast<std::uintptr_t>(probe) & ~(page - 1));
  (void)::madvise(start, 2 * page, MADV_HUGEPAGE);
  (void)::madvise(start, page, kMadvCollapse);
  std::free(probe);
}

}  // namespace ccs

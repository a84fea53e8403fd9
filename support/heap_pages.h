#pragma once
// Transparent huge pages for the heaps of a short program's threads (issue 8: the whole
// `synthesize` process is measured, and on its host a first touch of a page of anonymous memory
// costs about 10 us: BENCHMARKS.md, "Issue 8's process, eighth session").
//
// Why: glibc's malloc gives each thread its own arena, a fresh mapping that the thread then
// faults in page by page: about 330 faults in the paper's case, a tenth of its wall time. glibc
// can back its heaps with huge pages itself, but only through an environment variable read at
// start-up (GLIBC_TUNABLES=glibc.malloc.hugetlb=1), which a program cannot set for itself. The
// two calls below do the same for the arenas from inside the program, with public interfaces:
// mallopt(M_TOP_PAD) so that a new arena starts with 4 MB of usable memory (glibc sizes a new
// heap by the top pad), and on each thread madvise(MADV_HUGEPAGE) on that memory and
// MADV_COLLAPSE of its first 2 MB (Linux >= 6.1), which gives the arena one huge page at once
// instead of hundreds of faults. Both are hints: where the kernel has no transparent huge pages,
// or the range is not one mapping, madvise fails and nothing changes. No result depends on them.
//
// Only programs opt in (use_huge_page_heaps() in main): a library user, e.g. the Python module,
// keeps the C library's defaults, and its threads call nothing.

#include <malloc.h>
#include <sys/mman.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>

namespace ccs {

namespace support_detail {
inline std::atomic<bool> huge_page_heaps{false};
inline constexpr std::uintptr_t kHugePage = std::uintptr_t{2} << 20;  // x86-64's PMD size
inline constexpr int kTopPad = 4 << 20;  // two huge pages: glibc's hugetlb tunable uses 4 MB too
#ifdef MADV_COLLAPSE
inline constexpr int kMadvCollapse = MADV_COLLAPSE;
#else
inline constexpr int kMadvCollapse = 25;  // Linux 6.1's value; older kernels reject it (EINVAL)
#endif
}  // namespace support_detail

/// Opts the program in: sets malloc's top pad to 4 MB and lets back_thread_heap_with_huge_page()
/// act. As with glibc's own tunable, setting the top pad also fixes malloc's mmap and trim
/// thresholds at their defaults (128 kB) instead of letting them grow; the whole default spec,
/// with its 200,000-tick runs, takes the same CPU time either way (BENCHMARKS.md).
/// Call once at the start of main(), before any thread is started. False (and nothing changed)
/// where malloc is not glibc's and refuses the setting, e.g. under a sanitizer. Never throws.
inline bool use_huge_page_heaps() noexcept {
  if (::mallopt(M_TOP_PAD, support_detail::kTopPad) != 1) return false;
  support_detail::huge_page_heaps.store(true, std::memory_order_relaxed);
  return true;
}

/// On a thread the program starts, as its first action: asks the kernel for a huge page under
/// the first 2 MB of the thread's malloc arena (where its first allocation lands) and marks the
/// arena's first 4 MB for huge pages. Does nothing unless use_huge_page_heaps() was called.
/// Costs one 2 MB allocation of the kernel's per new arena (an arena reused from a thread that
/// ended is already backed: the collapse is then a no-op). Never throws; errors are ignored.
inline void back_thread_heap_with_huge_page() noexcept {
  using namespace support_detail;
  if (!huge_page_heaps.load(std::memory_order_relaxed)) return;
  void* probe = std::malloc(64);
  if (probe == nullptr) return;
  const std::uintptr_t extent = reinterpret_cast<std::uintptr_t>(probe) & ~(kHugePage - 1);
  std::free(probe);
  void* start = reinterpret_cast<void*>(extent);
  (void)::madvise(start, 2 * kHugePage, MADV_HUGEPAGE);
  (void)::madvise(start, kHugePage, kMadvCollapse);
}

}  // namespace ccs

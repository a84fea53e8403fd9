// What a first touch of anonymous memory costs on this host, and what the huge-page collapse of
// support/heap_pages.h costs instead (issue 8: the page faults of the whole process).
//
//   build/bench/bench_heap_pages --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// Items are 4 kB pages: items_per_second is pages per second, its inverse the time per page.

#include <benchmark/benchmark.h>
#include <sys/mman.h>

#include <cstddef>
#include <cstdint>

#include "support/heap_pages.h"

namespace {

constexpr std::size_t kPage = 4096;
constexpr std::size_t kTwoMb = std::size_t{2} << 20;

// A fresh 2 MB-aligned anonymous extent (inside a 4 MB mapping), unmapped by the destructor.
struct Extent {
  void* map =
      ::mmap(nullptr, 2 * kTwoMb, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  char* p =
      reinterpret_cast<char*>((reinterpret_cast<std::uintptr_t>(map) + kTwoMb - 1) & ~(kTwoMb - 1));
  ~Extent() {
    if (map != MAP_FAILED) ::munmap(map, 2 * kTwoMb);
  }
};

// Times `before(p)` on a fresh extent p and then one write to each of its 4 kB pages; the
// mapping and unmapping are not timed.
template <class Before>
void time_first_touch(benchmark::State& state, Before before) {
  for (auto _ : state) {
    state.PauseTiming();
    auto* e = new Extent;
    if (e->map == MAP_FAILED) {
      delete e;
      state.SkipWithError("mmap of 4 MB failed");
      break;
    }
    state.ResumeTiming();
    before(e->p);
    for (std::size_t off = 0; off < kTwoMb; off += kPage) e->p[off] = 1;
    benchmark::ClobberMemory();
    state.PauseTiming();
    delete e;
    state.ResumeTiming();
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * (kTwoMb / kPage)));
}

// Each 4 kB page of 2 MB written once: one page fault per page (the kernel zeroes it). Marked
// MADV_NOHUGEPAGE, so that a host in "always" mode measures the same thing.
void BM_FirstTouchSmallPages(benchmark::State& state) {
  time_first_touch(state, [](char* p) { (void)::madvise(p, kTwoMb, MADV_NOHUGEPAGE); });
}
BENCHMARK(BM_FirstTouchSmallPages)->Unit(benchmark::kMicrosecond);

// The same 2 MB as back_thread_heap_with_huge_page() treats a new arena: one page touched (the
// arena's header), MADV_HUGEPAGE and MADV_COLLAPSE, then every page written (no fault left).
void BM_FirstTouchAfterCollapse(benchmark::State& state) {
  time_first_touch(state, [](char* p) {
    p[0] = 1;
    (void)::madvise(p, kTwoMb, MADV_HUGEPAGE);
    (void)::madvise(p, kTwoMb, ccs::support_detail::kMadvCollapse);
  });
}
BENCHMARK(BM_FirstTouchAfterCollapse)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();

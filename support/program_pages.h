#pragma once
// The program's own code and read-only data mapped in one call at start-up (issue 8: the whole
// `synthesize` process is measured; BENCHMARKS.md, "The program's pages mapped at start-up").
//
// Why: the executable's code is file-backed, and the first run of code in a part of it that is
// not mapped yet takes a page fault, after which the kernel maps the 16 pages around it from the
// page cache. On the 2-core test host such a fault costs 15-22 us, and the paper's case took
// about 60 of them on its main thread alone, spread over the 2.6 MB of code it executes out of
// the binary's 7.8 MB. madvise(MADV_POPULATE_READ) (Linux >= 5.14) maps a whole range inside the
// kernel, without a trap per fault: 0.2 ms for the binary's 9 MB of read-only segments when they
// are in the page cache (the usual case for a program run again and again), plus their unmapping
// at exit; the measured gain is smaller than the faults' cost (BENCHMARKS.md). Where the file is
// not cached, the call reads all of it at once, the code never run included.
//
// A hint: no result depends on it. Only programs opt in (synthesize's main); a library user such
// as the Python module keeps the kernel's defaults.

#include <link.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>

namespace ccs {

namespace support_detail {
#ifdef MADV_POPULATE_READ
inline constexpr int kMadvPopulateRead = MADV_POPULATE_READ;
#else
inline constexpr int kMadvPopulateRead = 22;  // Linux 5.14's value; older kernels reject it
#endif

// Calls f(begin, end) for each of the program's (the first object dl_iterate_phdr reports)
// PT_LOAD segments without PF_W, page-aligned as the kernel maps them.
template <class F>
void for_each_read_only_segment(F f) {
  (void)::dl_iterate_phdr(
      [](dl_phdr_info* info, std::size_t, void* data) {
        F& visit = *static_cast<F*>(data);
        const auto page = static_cast<std::uintptr_t>(::sysconf(_SC_PAGESIZE));
        for (int i = 0; i < info->dlpi_phnum; ++i) {
          const ElfW(Phdr)& ph = info->dlpi_phdr[i];
          if (ph.p_type != PT_LOAD || (ph.p_flags & PF_W) != 0 || ph.p_memsz == 0) continue;
          visit((info->dlpi_addr + ph.p_vaddr) & ~(page - 1),
                (info->dlpi_addr + ph.p_vaddr + ph.p_memsz + page - 1) & ~(page - 1));
        }
        return 1;  // the program only
      },
      &f);
}
}  // namespace support_detail

/// Maps every page of the program's (the executable's, not its shared libraries') read-only and
/// executable segments, PT_LOAD without PF_W, with MADV_POPULATE_READ, so that running or reading
/// them later takes no page fault (until the kernel reclaims a page). Its pages then count in the
/// process's resident set (they are shared with the page cache, not copied). Returns false if the
/// kernel refused a segment (before Linux 5.14: EINVAL) or the program has none; the rest is
/// mapped anyway. Never throws.
inline bool populate_program_image() noexcept {
  bool ok = true;
  int segments = 0;
  support_detail::for_each_read_only_segment([&](std::uintptr_t begin, std::uintptr_t end) {
    ++segments;
    if (::madvise(reinterpret_cast<void*>(begin), end - begin, support_detail::kMadvPopulateRead) !=
        0)
      ok = false;
  });
  return ok && segments > 0;
}

}  // namespace ccs

// support/program_pages.h: after populate_program_image() every page of the program's read-only
// and executable segments is mapped (present in its page table), where before some were not.
// Runs in a forked child, so that the test process's own pages stay as the kernel left them.

#include <catch2/catch.hpp>

#include <fcntl.h>
#include <sys/utsname.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "support/program_pages.h"

namespace {

struct Range {
  std::uintptr_t begin, end;
};

// The program's PT_LOAD segments without PF_W, as populate_program_image() visits them (checked
// against the kernel's own mappings below).
std::vector<Range> read_only_segments() {
  std::vector<Range> out;
  ccs::support_detail::for_each_read_only_segment([&](std::uintptr_t begin, std::uintptr_t end) {
    out.push_back({begin, end});
  });
  return out;
}

// Whether every range lies inside mappings of the program's file (/proc/self/exe) that are
// readable and not writable, by /proc/self/maps: the kernel's view of the same segments, as a
// check of the program headers' arithmetic that does not repeat it.
bool inside_read_only_mappings_of_the_program(const std::vector<Range>& ranges) {
  std::error_code ec;
  const std::string exe = std::filesystem::read_symlink("/proc/self/exe", ec).string();
  if (ec) return false;
  std::vector<Range> maps;
  std::ifstream in("/proc/self/maps");
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream f(line);
    std::string span, perms, offset, dev, inode, path;
    if (!(f >> span >> perms >> offset >> dev >> inode >> path) || path != exe) continue;
    if (perms.size() < 2 || perms[0] != 'r' || perms[1] == 'w') continue;
    const std::size_t dash = span.find('-');
    maps.push_back({std::stoull(span.substr(0, dash), nullptr, 16),
                    std::stoull(span.substr(dash + 1), nullptr, 16)});
  }
  for (const Range& r : ranges) {
    // Adjacent mappings may split a range (a segment's pages mapped in two parts).
    std::uintptr_t covered = r.begin;
    for (bool grew = true; grew && covered < r.end;) {
      grew = false;
      for (const Range& m : maps)
        if (m.begin <= covered && covered < m.end) {
          covered = m.end;
          grew = true;
        }
    }
    if (covered < r.end) return false;
  }
  return true;
}

// Linux's version as major * 100 + minor (5.14 -> 514); 0 if unknown.
int kernel_version() {
  utsname u{};
  if (uname(&u) != 0) return 0;
  int major = 0, minor = 0;
  return std::sscanf(u.release, "%d.%d", &major, &minor) == 2 ? major * 100 + minor : 0;
}

// Pages of `ranges` not present in this process's page table (/proc/self/pagemap, bit 63;
// readable by the process itself, without privileges); -1 if pagemap cannot be read.
long absent_pages(const std::vector<Range>& ranges) {
  const int fd = open("/proc/self/pagemap", O_RDONLY);
  if (fd < 0) return -1;
  const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
  long absent = 0;
  std::vector<std::uint64_t> entries;
  for (const Range& r : ranges) {
    const std::size_t n = (r.end - r.begin) / page;
    entries.assign(n, 0);
    const auto bytes = static_cast<ssize_t>(n * sizeof(std::uint64_t));
    if (pread(fd, entries.data(), static_cast<std::size_t>(bytes),
              static_cast<off_t>(r.begin / page * sizeof(std::uint64_t))) != bytes) {
      close(fd);
      return -1;
    }
    for (std::uint64_t e : entries)
      if ((e >> 63) == 0) ++absent;
  }
  close(fd);
  return absent;
}

}  // namespace

TEST_CASE("populate_program_image maps every page of the program's read-only segments",
          "[support][program_pages]") {
  const std::vector<Range> ranges = read_only_segments();
  REQUIRE(!ranges.empty());  // the code (with or without separate read-only data)
  REQUIRE(inside_read_only_mappings_of_the_program(ranges));
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    // 10: pagemap unreadable; 11: nothing to show (every page already mapped, so the check
    // below could not fail); 12: the kernel refused; 13: pages still absent after the call.
    const long before = absent_pages(ranges);
    if (before < 0) _exit(10);
    if (before == 0) _exit(11);
    if (!ccs::populate_program_image()) _exit(12);
    _exit(absent_pages(ranges) == 0 ? 0 : 13);
  }
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  REQUIRE(WIFEXITED(status));
  const int code = WEXITSTATUS(status);
  if (code == 10) {
    WARN("/proc/self/pagemap cannot be read here: nothing to check");
    return;
  }
  if (code == 12 && kernel_version() < 514) {
    WARN("MADV_POPULATE_READ refused on Linux " << kernel_version() / 100 << "."
                                                << kernel_version() % 100 << " (< 5.14)");
    return;
  }
  INFO("child's exit code " << code
                            << " (11: no page was absent before the call, 12: MADV_POPULATE_READ "
                               "refused on Linux >= 5.14, 13: pages absent after it)");
  CHECK(code == 0);
}

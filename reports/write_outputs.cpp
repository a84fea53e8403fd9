// write_design_outputs: all files first into a fresh temporary folder, fsync'ed, then moved into
// place with rename(2), so a reader (or a crash) never sees a half-written file. Into an
// existing folder each file replaces its old version; the old versions are kept (hard links,
// else copies) until every rename has succeeded, so a failure half-way restores them.

#include <errno.h>
#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <optional>
#include <system_error>

#include "plant_models/errors.h"
#include "reports/figures.h"
#include "reports/report_util.h"
#include "reports/reports.h"
#include "reports/verification_out.h"
#include "reports/write_hook.h"

namespace ccs {

namespace reports_detail {
namespace {
WriteHook& hook_slot() {
  static WriteHook hook;
  return hook;
}
}  // namespace
void set_write_hook(WriteHook hook) { hook_slot() = std::move(hook); }
}  // namespace reports_detail

namespace {

namespace fs = std::filesystem;
using namespace reports_detail;

void call_hook(std::string_view stage, const fs::path& p) {
  if (hook_slot()) hook_slot()(stage, p.string());
}

[[noreturn]] void fail(const std::string& what, const fs::path& p, int err) {
  throw InputError(
      fmt::format("output folder: cannot {} '{}': {}", what, p.string(), std::strerror(err)));
}

void fsync_path(const fs::path& p, bool directory) {
  const int fd = ::open(p.c_str(), (directory ? O_RDONLY | O_DIRECTORY : O_RDONLY) | O_CLOEXEC);
  if (fd < 0) fail("open", p, errno);
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  // Some file systems cannot sync a directory (EINVAL); the data files themselves were synced.
  if (rc != 0 && !(directory && err == EINVAL)) fail("sync", p, err);
}

// Creates a new file (never overwrites: O_EXCL) and writes all of `text`, then syncs it.
void write_new_file(const fs::path& p, const std::string& text) {
  call_hook("write", p);
  const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0) fail("create", p, errno);
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      fail("write", p, err);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    fail("sync", p, err);
  }
  if (::close(fd) != 0) fail("close", p, errno);
}

// A fresh folder "<base><n>" (n = "", "-1", "-2", ...): mkdir fails on an existing name, so a
// folder left by an earlier crashed run with the same pid is never reused.
fs::path make_fresh_dir(const std::string& base) {
  for (int n = 0; n < 1000; ++n) {
    const fs::path p = n == 0 ? fs::path(base) : fs::path(fmt::format("{}-{}", base, n));
    if (::mkdir(p.c_str(), 0777) == 0) return p;
    if (errno != EEXIST) fail("create the temporary folder", p, errno);
  }
  fail("find a free name for the temporary folder", fs::path(base), EEXIST);
}

// Removes the temporary folder and the parent folders this call created, without throwing.
struct Cleanup {
  std::optional<fs::path> tmp;
  std::vector<fs::path> created_parents;  // outermost first
  bool armed = true;
  ~Cleanup() {
    if (!armed) return;
    std::error_code ec;
    if (tmp) fs::remove_all(*tmp, ec);
    for (auto it = created_parents.rbegin(); it != created_parents.rend(); ++it)
      fs::remove(*it, ec);  // empty only
  }
};

struct Entry {
  std::string name;
  std::string text;  // empty for figures (written by PLplot)
  bool is_figure = false;
};

}  // namespace

WrittenOutputs write_design_outputs(const SpecFile& spec, const DesignResult& result,
                                    const OutputOptions& options,
                                    const VerificationReport* verification) {
  if (options.directory.empty()) throw InputError("output folder: the path is empty");
  const fs::path dir = fs::path(options.directory).lexically_normal();
  const fs::path target = dir.has_filename() ? dir : dir.parent_path();  // "out/x/" -> "out/x"

  // Every text that can fail to build is built before anything touches the disk.
  std::vector<Entry> entries;
  entries.push_back({"design.json", design_json(spec, result, options.tool_version, verification)});
  if (has_kstar(result)) {
    entries.push_back({"gains.json", gains_json(spec, result)});
    entries.push_back({"gains.h", gains_header(spec, result)});
  }

  std::error_code ec;
  const fs::file_status st = fs::symlink_status(target, ec);
  if (ec && ec != std::errc::no_such_file_or_directory) fail("inspect", target, ec.value());
  bool existed = false;
  if (fs::exists(st)) {
    if (fs::is_symlink(st))
      existed = fs::is_directory(fs::status(target, ec));
    else
      existed = fs::is_directory(st);
    if (!existed) fail("use as a folder (it is a file)", target, ENOTDIR);
  }

  Cleanup cleanup;
  fs::path tmp;
  if (existed) {
    tmp = make_fresh_dir((target / fmt::format(".ccs-tmp-{}", ::getpid())).string());
    cleanup.tmp = tmp;
  } else {
    // Parents the tool creates (e.g. "out/" of the default "out/<design>") are removed again on
    // failure; an existing ancestor is never touched.
    const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
    std::vector<fs::path> missing;
    for (fs::path p = parent; !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
      missing.insert(missing.begin(), p);
      if (p == p.parent_path()) break;
    }
    for (const fs::path& p : missing) {
      if (::mkdir(p.c_str(), 0777) != 0 && errno != EEXIST) fail("create", p, errno);
      cleanup.created_parents.push_back(p);
    }
    tmp = make_fresh_dir(fmt::format("{}.tmp-{}", target.string(), ::getpid()));
    cleanup.tmp = tmp;
  }

  for (const Entry& e : entries) write_new_file(tmp / e.name, e.text);
  std::vector<std::string> figure_files;
  if (options.figures) {
    figure_files = write_figures(spec, result, tmp.string());
    if (verification) {
      const auto more = write_verification_figures(*verification, tmp.string());
      figure_files.insert(figure_files.end(), more.begin(), more.end());
    }
    for (const auto& f : figure_files) {
      call_hook("write", tmp / f);
      fsync_path(tmp / f, false);
      entries.push_back({f, "", true});
    }
  }
  entries.push_back(
      {"report.md", report_markdown(spec, result, options, figure_files, verification)});
  write_new_file(tmp / "report.md", entries.back().text);
  fsync_path(tmp, true);

  WrittenOutputs out;
  out.directory = options.directory;
  for (const Entry& e : entries) out.files.push_back((target / e.name).string());

  if (!existed) {
    call_hook("rename", target);
    if (::rename(tmp.c_str(), target.c_str()) != 0)
      fail("move the finished folder into place as", target, errno);
    cleanup.tmp.reset();  // it is the output folder now
    cleanup.armed = false;
    const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
    fsync_path(parent, true);
    return out;
  }

  // Existing folder: keep every old version until all renames are done.
  const fs::path backup = tmp / ".old";
  if (::mkdir(backup.c_str(), 0777) != 0) fail("create", backup, errno);
  std::vector<std::optional<fs::path>> old(entries.size());
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const fs::path dst = target / entries[i].name;
    const fs::file_status ds = fs::symlink_status(dst, ec);
    if (!fs::exists(ds)) continue;
    if (fs::is_directory(ds)) fail("replace a folder with the file", dst, EISDIR);
    const fs::path keep = backup / entries[i].name;
    if (::link(dst.c_str(), keep.c_str()) != 0) {
      fs::copy_file(dst, keep, fs::copy_options::copy_symlinks, ec);
      if (ec) fail("keep the old version of", dst, ec.value());
    }
    old[i] = keep;
  }
  std::size_t moved = 0;
  try {
    for (; moved < entries.size(); ++moved) {
      const fs::path dst = target / entries[moved].name;
      call_hook("rename", dst);
      if (::rename((tmp / entries[moved].name).c_str(), dst.c_str()) != 0)
        fail("replace", dst, errno);
    }
  } catch (...) {
    for (std::size_t i = moved; i-- > 0;) {
      const fs::path dst = target / entries[i].name;
      if (old[i])
        ::rename(old[i]->c_str(), dst.c_str());
      else
        ::unlink(dst.c_str());
    }
    throw;
  }
  fsync_path(target, true);
  return out;  // the Cleanup removes the temporary folder and the old versions
}

}  // namespace ccs

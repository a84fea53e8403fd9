// write_design_outputs: all files first into a fresh temporary folder, fsync'ed, then moved into
// place with rename(2), so a reader (or a crash) never sees a half-written file. Into an
// existing folder each file replaces its old version; the old versions are kept (hard links,
// else copies) until every rename has succeeded, so a failure half-way restores them.
//
// The output set is replaced as one unit: the manifest (kManifestName) lists, with their
// SHA-256, the files the last run wrote; the next run removes those of them it does not write
// again (and only if they still hold what the tool wrote), so a folder never mixes two designs.
// The commit (reading the old manifest, the renames, the removals) runs under an advisory lock
// (flock on kLockName in the folder), so two runs into the same folder cannot interleave.
//
// The temporary folder is removed on every exit path: by a destructor on exceptions, and by an
// async-signal-safe handler (paths stored beforehand) on SIGINT, SIGTERM, SIGHUP, SIGQUIT and,
// as a best effort, on crashes (SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT) and exit().

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <new>
#include <optional>
#include <set>
#include <system_error>
#include <thread>
#include <type_traits>

#include "plant_models/errors.h"
#include "reports/figures.h"
#include "reports/report_util.h"
#include "reports/reports.h"
#include "reports/verification_out.h"
#include "reports/write_hook.h"
#include "support/async_signals.h"
#include "support/heap_pages.h"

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

constexpr const char* kManifestName = ".ccsynth-outputs";
constexpr const char* kLockName = ".ccsynth-lock";

void call_hook(std::string_view stage, const fs::path& p) {
  if (hook_slot()) hook_slot()(stage, p.string());
}

[[noreturn]] void fail(const std::string& what, const fs::path& p, int err) {
  throw_output_error(what, p.string(), err);
}

// ---- Cleanup on signals and exit() --------------------------------------------------------
//
// A signal handler may only make async-signal-safe calls and must not allocate, so everything
// it needs is stored before it is needed, in fixed arrays: the temporary folder, the innermost
// parent folder this run created with the number of created levels, and the lock file while it
// is held. A path too long for the arrays is simply not cleaned on a signal (best effort).

constexpr int kMaxTreeDepth = 4;  // the temporary folder, its ".old", and some slack
constexpr int kCrashSignals[] = {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT};

struct EmergencyState {
  char tmp[PATH_MAX];
  char parent[PATH_MAX];
  char lock[PATH_MAX];
  std::atomic<bool> tmp_set{false};
  std::atomic<int> parent_levels{0};
  std::atomic<bool> lock_set{false};
  // While the renames into place run, a removal of the temporary folder would destroy the
  // only copies of the old versions: an asynchronous signal is only recorded then and raised
  // again once the commit is complete; a crash there skips the temporary folder.
  std::atomic<bool> committing{false};
  std::atomic<int> pending_signal{0};
  std::atomic<bool> cleaned{false};
};
EmergencyState g_emergency;
std::atomic<bool> g_emergency_in_use{false};  // one write at a time owns the handlers
alignas(8) char g_dirent_buffer[kMaxTreeDepth + 1][4096];

static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<int>::is_always_lock_free,
              "the signal handler needs lock-free atomics");

bool store_path(char (&dst)[PATH_MAX], const std::string& s) {
  if (s.size() >= PATH_MAX || s.find('\0') != std::string::npos) return false;
  std::memcpy(dst, s.c_str(), s.size() + 1);
  return true;
}

bool is_dot_entry(const char* name) {
  return name[0] == '.' && (name[1] == '\0' || (name[1] == '.' && name[2] == '\0'));
}

// Removes `name` relative to `parent_fd` (a file, or a folder tree at most kMaxTreeDepth deep)
// with async-signal-safe calls only: unlinkat, openat, getdents64, lseek, close. Best effort.
void remove_tree_at(int parent_fd, const char* name, int depth) {
  if (::unlinkat(parent_fd, name, 0) == 0 || (errno != EISDIR && errno != EPERM)) return;
  if (depth >= kMaxTreeDepth) return;
  const int fd = ::openat(parent_fd, name, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) return;
  char* const buffer = g_dirent_buffer[depth];
  // Entries removed while a directory is read can make the reading skip others: read it again
  // from the start until it is empty (a few passes; a file that cannot be removed ends it).
  for (int pass = 0; pass < 8; ++pass) {
    bool saw_entry = false;
    ::lseek(fd, 0, SEEK_SET);
    for (;;) {
      const ssize_t n = ::getdents64(fd, buffer, sizeof g_dirent_buffer[depth]);
      if (n <= 0) break;
      for (ssize_t off = 0; off < n;) {
        unsigned short reclen = 0;
        std::memcpy(&reclen, buffer + off + offsetof(struct dirent64, d_reclen), sizeof reclen);
        const char* entry = buffer + off + offsetof(struct dirent64, d_name);
        off += reclen;
        if (reclen == 0) break;
        if (is_dot_entry(entry)) continue;
        saw_entry = true;
        remove_tree_at(fd, entry, depth + 1);
      }
    }
    if (!saw_entry) break;
  }
  ::close(fd);
  ::unlinkat(parent_fd, name, AT_REMOVEDIR);
}

// The cleanup itself, for a signal handler or exit(): async-signal-safe, runs once.
void emergency_cleanup(bool crashed) {
  if (g_emergency.cleaned.exchange(true)) return;
  const bool keep_tmp = crashed && g_emergency.committing.load();
  if (g_emergency.tmp_set.load() && !keep_tmp) remove_tree_at(AT_FDCWD, g_emergency.tmp, 0);
  // Created parents, innermost first; rmdir only removes them while they are empty.
  for (int level = g_emergency.parent_levels.load(); level > 0; --level) {
    if (::rmdir(g_emergency.parent) != 0) break;
    char* slash = std::strrchr(g_emergency.parent, '/');
    if (slash == nullptr || slash == g_emergency.parent) break;
    *slash = '\0';
  }
  if (g_emergency.lock_set.load()) ::unlink(g_emergency.lock);
}

void on_signal(int sig) {
  const int saved_errno = errno;
  const bool crash =
      std::find(std::begin(kCrashSignals), std::end(kCrashSignals), sig) != std::end(kCrashSignals);
  if (!crash && g_emergency.committing.load()) {
    g_emergency.pending_signal.store(sig);  // raised again when the commit is complete
    errno = saved_errno;
    return;
  }
  emergency_cleanup(crash);
  // Die of the same signal, with its default action (core dump, exit status): the signal is
  // blocked while this handler runs, so it is delivered as soon as the handler returns.
  struct sigaction dfl {};
  dfl.sa_handler = SIG_DFL;
  ::sigemptyset(&dfl.sa_mask);
  ::sigaction(sig, &dfl, nullptr);
  ::raise(sig);
  errno = saved_errno;
}

void on_exit_cleanup() {
  if (g_emergency_in_use.load()) emergency_cleanup(false);
}

}  // namespace

void reports_detail::exit_now(int status) noexcept {
  on_exit_cleanup();
  ::_exit(status);
}

void reports_detail::block_async_signals() noexcept {
  const sigset_t set = async_signal_set();
  ::pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

namespace {

// Installs the handlers for the duration of one write, only over signals left at their default
// action (an ignored SIGHUP under nohup stays ignored; a handler of the program stays its own),
// and restores them afterwards. Registers the exit() cleanup once per process.
class EmergencyCleanup {
 public:
  EmergencyCleanup() {
    bool expected = false;
    if (!g_emergency_in_use.compare_exchange_strong(expected, true)) return;  // best effort
    active_ = true;
    g_emergency.tmp_set = false;
    g_emergency.parent_levels = 0;
    g_emergency.lock_set = false;
    g_emergency.committing = false;
    g_emergency.pending_signal = 0;
    g_emergency.cleaned = false;
    static std::once_flag once;
    std::call_once(once, [] { std::atexit(on_exit_cleanup); });
    struct sigaction ours {};
    ours.sa_handler = on_signal;
    ::sigemptyset(&ours.sa_mask);
    ours.sa_flags = SA_RESTART;  // an interrupted write or flock resumes after a deferred signal
    std::size_t i = 0;
    for (int sig : kAsyncSignals) install(ours, sig, i++);
    for (int sig : kCrashSignals) install(ours, sig, i++);
  }
  EmergencyCleanup(const EmergencyCleanup&) = delete;
  EmergencyCleanup& operator=(const EmergencyCleanup&) = delete;
  ~EmergencyCleanup() {
    if (!active_) return;
    g_emergency.tmp_set = false;
    g_emergency.parent_levels = 0;
    g_emergency.lock_set = false;
    for (std::size_t i = 0; i < kCount; ++i)
      if (installed_[i]) ::sigaction(signal_[i], &old_[i], nullptr);
    g_emergency_in_use = false;
  }

  void set_tmp(const fs::path& p) {
    if (!active_) return;
    g_emergency.tmp_set = false;
    g_emergency.tmp_set = store_path(g_emergency.tmp, p.string());
  }
  void clear_tmp() {
    if (active_) g_emergency.tmp_set = false;
  }
  void set_parents(const fs::path& innermost, int levels) {
    if (!active_) return;
    g_emergency.parent_levels = 0;
    if (store_path(g_emergency.parent, innermost.string())) g_emergency.parent_levels = levels;
  }
  void clear_parents() {
    if (active_) g_emergency.parent_levels = 0;
  }
  void set_lock(const fs::path& p) {
    if (!active_) return;
    g_emergency.lock_set = false;
    g_emergency.lock_set = store_path(g_emergency.lock, p.string());
  }
  void clear_lock() {
    if (active_) g_emergency.lock_set = false;
  }
  void begin_commit() {
    if (active_) g_emergency.committing = true;
  }
  // Ends the commit; a signal that came during it is raised now (and ends the process, after
  // the cleanup of what is left: the old versions and the lock).
  void end_commit() {
    if (!active_) return;
    g_emergency.committing = false;
    if (const int sig = g_emergency.pending_signal.exchange(0); sig != 0) on_signal(sig);
  }

 private:
  static constexpr std::size_t kCount = std::size(kAsyncSignals) + std::size(kCrashSignals);
  void install(const struct sigaction& ours, int sig, std::size_t i) {
    signal_[i] = sig;
    struct sigaction old {};
    if (::sigaction(sig, &ours, &old) != 0) return;
    const bool was_default = !(old.sa_flags & SA_SIGINFO) && old.sa_handler == SIG_DFL;
    if (!was_default) {
      ::sigaction(sig, &old, nullptr);
      return;
    }
    old_[i] = old;
    installed_[i] = true;
  }
  bool active_ = false;
  int signal_[kCount] = {};
  struct sigaction old_[kCount] = {};
  bool installed_[kCount] = {};
};

// ---- Files ----------------------------------------------------------------------------------

void fsync_path(const fs::path& p, bool directory) {
  const int fd = ::open(p.c_str(), (directory ? O_RDONLY | O_DIRECTORY : O_RDONLY) | O_CLOEXEC);
  if (fd < 0) fail("open", p, errno);
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  // Some file systems cannot sync a directory (EINVAL); the data files themselves were synced.
  if (rc != 0 && !(directory && err == EINVAL)) fail("sync", p, err);
}

// Creates a new file (never overwrites: O_EXCL) and writes all of `text`, then syncs it; with
// sync = false it only starts the write-back (sync_file_range) and the caller syncs the file
// later (fsync_path): the disk then writes it while the rest is built, and the fsyncs at the
// end find their data written and their metadata committed together (8 files of 50 kB on this
// host: 2.4 ms synced one by one, 1.7 ms so).
void write_new_file(const fs::path& p, const std::string& text, bool sync = true) {
  call_hook("write", p);
  const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0) fail("create", p, errno);
  if (const int err = write_all(fd, text); err != 0) {
    ::close(fd);
    fail("write", p, err);
  }
  if (!sync) {
    ::sync_file_range(fd, 0, 0, SYNC_FILE_RANGE_WRITE);  // a hint: fsync_path is what counts
  } else if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    fail("sync", p, err);
  }
  if (::close(fd) != 0) fail("close", p, errno);
}

// The bytes of a regular file (not following a symlink), or nothing if it is not one, cannot be
// read or is larger than `max_bytes`.
std::optional<std::string> read_regular_file(const fs::path& p, std::size_t max_bytes) {
  const int fd = ::open(p.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) ||
      static_cast<std::size_t>(st.st_size) > max_bytes) {
    ::close(fd);
    return std::nullopt;
  }
  std::string text;
  char buf[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      ::close(fd);
      return std::nullopt;
    }
    if (n == 0) break;
    text.append(buf, static_cast<std::size_t>(n));
    if (text.size() > max_bytes) {
      ::close(fd);
      return std::nullopt;
    }
  }
  ::close(fd);
  return text;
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

// The temporary folder and the parent folders this call created: removed on every exit path
// that is not a success (the destructor for exceptions, EmergencyCleanup for signals).
class Scratch {
 public:
  Scratch() = default;
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;
  ~Scratch() {
    std::error_code ec;
    if (tmp_) fs::remove_all(*tmp_, ec);
    for (auto it = parents_.rbegin(); it != parents_.rend(); ++it) fs::remove(*it, ec);  // empty
  }
  void set_tmp(const fs::path& p) {
    tmp_ = p;
    emergency_.set_tmp(p);
  }
  // The temporary folder became the output folder: nothing to remove any more.
  void keep_all() {
    emergency_.clear_tmp();
    emergency_.clear_parents();
    tmp_.reset();
    parents_.clear();
  }
  void add_parent(const fs::path& p) {
    parents_.push_back(p);
    emergency_.set_parents(p, static_cast<int>(parents_.size()));
  }
  EmergencyCleanup& emergency() { return emergency_; }

 private:
  EmergencyCleanup emergency_;  // declared first: destroyed last, after the removal above
  std::optional<fs::path> tmp_;
  std::vector<fs::path> parents_;  // outermost first
};

// The advisory lock of one output folder: flock on kLockName inside it. Whoever holds the lock
// removes the lock file before releasing it, and a waiter that then gets the lock on the
// removed file sees that the path no longer names its file and tries again, so at most one run
// holds the lock and no lock file is left behind.
class FolderLock {
 public:
  FolderLock(const fs::path& folder, EmergencyCleanup& emergency)
      : path_(folder / kLockName), emergency_(emergency) {
    call_hook("lock", path_);
    for (;;) {
      fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0666);
      if (fd_ < 0) fail("create the lock file", path_, errno);
      while (::flock(fd_, LOCK_EX) != 0) {
        if (errno == EINTR) continue;
        const int err = errno;
        ::close(fd_);
        fail("lock", path_, err);
      }
      struct stat held {
      }, named{};
      if (::fstat(fd_, &held) == 0 && ::stat(path_.c_str(), &named) == 0 &&
          held.st_dev == named.st_dev && held.st_ino == named.st_ino)
        break;
      ::close(fd_);  // the previous holder removed it: lock the file that is there now
    }
    emergency_.set_lock(path_);
  }
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;
  ~FolderLock() {
    // Forget the path first: once unlinked, the name may be another run's lock file.
    emergency_.clear_lock();
    ::unlink(path_.c_str());
    ::close(fd_);
  }

 private:
  fs::path path_;
  EmergencyCleanup& emergency_;
  int fd_ = -1;
};

// ---- The manifest ---------------------------------------------------------------------------

struct ManifestEntry {
  std::string name;
  std::string sha256;  // 64 lowercase hex digits
};

// A name the manifest may list: a plain visible file in the folder itself (never a path, never
// a hidden file such as the manifest, the lock or a temporary folder).
bool plain_output_name(std::string_view name) {
  return !name.empty() && name.front() != '.' && name.find('/') == std::string_view::npos &&
         name.find('\0') == std::string_view::npos;
}

// One line per file, "<sha256>  <name>" (the format of sha256sum, so that `sha256sum -c` checks
// the folder).
std::string manifest_text(const std::vector<ManifestEntry>& entries) {
  std::string s;
  for (const auto& e : entries) s += fmt::format("{}  {}\n", e.sha256, e.name);
  return s;
}

// The manifest in `folder`, or none: a missing, unreadable or foreign file lists nothing, and a
// line that is not "<64 hex>  <plain name>" is skipped, so that nothing is removed on its word.
std::vector<ManifestEntry> read_manifest(const fs::path& folder) {
  std::vector<ManifestEntry> out;
  const auto text = read_regular_file(folder / kManifestName, std::size_t{1} << 20);
  if (!text) return out;
  std::size_t pos = 0;
  while (pos < text->size()) {
    std::size_t end = text->find('\n', pos);
    if (end == std::string::npos) end = text->size();
    const std::string_view line(text->data() + pos, end - pos);
    pos = end + 1;
    if (line.size() < 67 || line[64] != ' ' || line[65] != ' ') continue;
    const std::string_view hash = line.substr(0, 64), name = line.substr(66);
    if (!std::all_of(hash.begin(), hash.end(),
                     [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); }))
      continue;
    if (plain_output_name(name)) out.push_back({std::string(name), std::string(hash)});
  }
  return out;
}

// Files of the old manifest that this run does not write and that still hold exactly what the
// tool wrote (same SHA-256, a regular file): the ones to remove. A file changed since, or
// replaced by a folder or a symlink, is the user's now and stays.
std::vector<std::string> stale_outputs(const fs::path& folder, const std::set<std::string>& now) {
  constexpr std::size_t kMaxOutputBytes = std::size_t{256} << 20;  // larger: not ours
  std::vector<std::string> stale;
  for (const ManifestEntry& e : read_manifest(folder)) {
    if (now.count(e.name) != 0) continue;
    if (std::find(stale.begin(), stale.end(), e.name) != stale.end()) continue;
    const auto bytes = read_regular_file(folder / e.name, kMaxOutputBytes);
    if (bytes && sha256_hex(*bytes) == e.sha256) stale.push_back(e.name);
  }
  return stale;
}

struct Entry {
  std::string name;
  std::string text;  // the file's bytes (for a figure, the SVG PLplot drew)
};

// Draws every figure in memory (PLplot) and returns them in the order the figure functions name
// them. Runs on the figures' thread (or a thread of its own) while the text outputs are built
// and written: it touches no file, PLplot is used by that one thread (figures.cpp also holds its
// mutex), and the threads share only const inputs. The step figure's responses (`step`) are
// computed by the thread that writes the outputs meanwhile, so the servo sweep and the spec
// values, whose data are the design's, are drawn first.
// PLplot sets LC_NUMERIC to "C" around its driver calls (setlocale, process-wide); with the
// process already in "C" for numbers (synthesize never changes it; Python keeps it) glibc
// leaves the locale untouched, so the other thread's number formatting cannot change.
std::vector<Entry> draw_figures(const SpecFile& spec, const DesignResult& result,
                                const VerificationReport* verification,
                                const std::shared_future<StepFigureData>& step) {
  FigureCapture capture;
  const std::string dir = ".";  // a placeholder: the capture keeps the file names only
  const std::string sweep = write_servo_sweep_figure(spec, result, dir);
  std::vector<std::string> files = write_figures(spec, result, dir, step);
  if (!sweep.empty()) files.push_back(sweep);
  if (verification) {
    const auto more = write_verification_figures(*verification, dir);
    files.insert(files.end(), more.begin(), more.end());
    if (verification->campaign) {
      const auto mc = write_campaign_figures(spec, *verification->campaign, dir);
      files.insert(files.end(), mc.begin(), mc.end());
    }
  }
  // The functions name what they drew; a figure named but not drawn (or drawn twice) is a bug.
  auto& drawn = capture.figures();
  std::vector<std::string> named = files, made;
  for (const auto& d : drawn) made.push_back(d.first);
  std::sort(named.begin(), named.end());
  std::sort(made.begin(), made.end());
  if (made != named || std::adjacent_find(made.begin(), made.end()) != made.end())
    throw NumericalError(fmt::format("figures: drew [{}] but named [{}]", fmt::join(made, ", "),
                                     fmt::join(files, ", ")));
  std::vector<Entry> out;
  for (const auto& f : files)
    for (auto& d : drawn)
      if (d.first == f) out.push_back({f, std::move(d.second)});
  return out;
}

// The first action of each helper thread this file starts: the asynchronous signals blocked
// (they go to the thread that writes the outputs, whose handlers clean the folder) and the
// thread's heap on a huge page (support/heap_pages.h).
void enter_helper_thread() noexcept {
  block_async_signals();
  back_thread_heap_with_huge_page();
}

// f() on a helper thread of its own (enter_helper_thread()); if no thread can be started,
// deferred to whoever waits for the result, on that thread.
template <class F>
std::future<std::invoke_result_t<F>> on_helper_thread(F f) {
  try {
    return std::async(std::launch::async, [f] {
      enter_helper_thread();
      return f();
    });
  } catch (const std::system_error&) {
    return std::async(std::launch::deferred, f);
  }
}

// The figures' own thread (start_figure_thread()): it loads PLplot's library at once, then runs
// the jobs it is given in order (the driver's warm-up, then each write_design_outputs' drawing),
// so that the drawing starts on a thread that has PLplot loaded and its heap backed, without a
// thread's creation and a new heap's first huge page on the way (0.4 + 0.75 ms of the paper's
// case: BENCHMARKS.md). Never destroyed: like the worker pool's threads it waits on its members
// until the process ends; wait_idle() is what a program does before it exits, so that no job
// runs while static objects are destroyed.
class FigureThread {
 public:
  FigureThread() : pid_(::getpid()) {}
  FigureThread(const FigureThread&) = delete;
  FigureThread& operator=(const FigureThread&) = delete;

  // Null if no thread can be started.
  static FigureThread* start() noexcept {
    FigureThread* t = nullptr;
    try {
      t = new FigureThread;  // its queue allocates too
    } catch (...) {
      return nullptr;
    }
    try {
      // Created with the asynchronous signals blocked, as the worker pool's threads are: they
      // go to the thread that writes the outputs.
      const AsyncSignalsBlockedHere blocked;
      std::thread(&FigureThread::serve, t).detach();
    } catch (...) {
      delete t;
      return nullptr;
    }
    return t;
  }
  // Runs job() on the thread after the jobs posted before it. job must not throw.
  void post(std::function<void()> job) {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      jobs_.push_back(std::move(job));
    }
    work_cv_.notify_one();
  }
  void wait_idle() noexcept {
    std::unique_lock<std::mutex> lock(mutex_);
    idle_cv_.wait(lock, [this] { return !busy_ && jobs_.empty(); });
  }
  // False in a fork of the process that started it: the fork has its memory but not its thread.
  bool usable() const noexcept { return ::getpid() == pid_; }

 private:
  [[noreturn]] void serve() noexcept {
    enter_helper_thread();
    // The library only: no PLplot call, so no PLplot error can end the process here.
    try {
      require_figures();
    } catch (...) {
      // reported by require_figures() and the first figure
    }
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      busy_ = false;
      idle_cv_.notify_all();
      work_cv_.wait(lock, [this] { return !jobs_.empty(); });
      std::function<void()> job = std::move(jobs_.front());
      jobs_.pop_front();
      busy_ = true;
      lock.unlock();
      job();
      job = nullptr;  // its captures go before the thread says it is idle
      lock.lock();
    }
  }

  const pid_t pid_;
  std::mutex mutex_;
  std::condition_variable work_cv_, idle_cv_;
  std::deque<std::function<void()>> jobs_;  // guarded by mutex_
  bool busy_ = true;                        // guarded by mutex_; true while loading PLplot
};

// Set once by start_figure_thread(), before the program starts other threads that write.
std::atomic<FigureThread*> g_figure_thread{nullptr};

// The figures' thread, if this process started it (null in a fork, and before the start).
FigureThread* figure_thread() noexcept {
  FigureThread* const t = g_figure_thread.load(std::memory_order_acquire);
  return t != nullptr && t->usable() ? t : nullptr;
}

// f() on the figures' thread if the program started it, else on a helper thread of its own.
// The result's future does not wait in its destructor: the caller waits (FinishedBeforeReturn).
template <class F>
std::future<std::invoke_result_t<F>> on_figure_thread(F f) {
  FigureThread* const t = figure_thread();
  if (t == nullptr) return on_helper_thread(std::move(f));
  auto task = std::make_shared<std::packaged_task<std::invoke_result_t<F>()>>(std::move(f));
  std::future<std::invoke_result_t<F>> out = task->get_future();
  t->post([task] { (*task)(); });
  return out;
}

// Waits for a future on every way out of a scope, so that a job that reads the scope's objects
// is done before they are destroyed. A deferred one (no thread could be started) has not run
// and will not: nothing to wait for.
template <class T>
struct FinishedBeforeReturn {
  std::future<T>& f;
  ~FinishedBeforeReturn() {
    if (f.valid() && f.wait_for(std::chrono::seconds(0)) != std::future_status::deferred) f.wait();
  }
};

// Keeps the old version of `dst` as `keep` (a hard link, else a copy). False if there is none.
bool keep_old_version(const fs::path& dst, const fs::path& keep) {
  std::error_code ec;
  const fs::file_status ds = fs::symlink_status(dst, ec);
  if (!fs::exists(ds)) return false;
  if (fs::is_directory(ds)) fail("replace a folder with the file", dst, EISDIR);
  if (::link(dst.c_str(), keep.c_str()) != 0) {
    fs::copy_file(dst, keep, fs::copy_options::copy_symlinks, ec);
    if (ec) fail("keep the old version of", dst, ec.value());
  }
  return true;
}

// Moves the finished files of `tmp` into the existing folder `target`, under its lock: each over
// its old version, then removes the old manifest's files this run does not write. If any step
// fails, every file is put back as it was (old versions, removed files) and the error rethrown.
void commit_into_existing(const fs::path& tmp, const fs::path& target,
                          const std::vector<std::string>& names, Scratch& scratch) {
  const FolderLock lock(target, scratch.emergency());
  const std::set<std::string> now(names.begin(), names.end());
  const std::vector<std::string> stale = stale_outputs(target, now);

  // Every old version is kept until all renames and removals are done.
  const fs::path backup = tmp / ".old";
  if (::mkdir(backup.c_str(), 0777) != 0) fail("create", backup, errno);
  std::vector<bool> had_old(names.size(), false);
  for (std::size_t i = 0; i < names.size(); ++i)
    had_old[i] = keep_old_version(target / names[i], backup / names[i]);
  for (const std::string& name : stale) keep_old_version(target / name, backup / name);

  scratch.emergency().begin_commit();
  std::size_t moved = 0, removed = 0;
  try {
    for (; moved < names.size(); ++moved) {
      const fs::path dst = target / names[moved];
      call_hook("rename", dst);
      if (::rename((tmp / names[moved]).c_str(), dst.c_str()) != 0) fail("replace", dst, errno);
    }
    for (; removed < stale.size(); ++removed) {
      const fs::path dst = target / stale[removed];
      call_hook("remove", dst);
      if (::unlink(dst.c_str()) != 0 && errno != ENOENT)
        fail("remove the earlier design's file", dst, errno);
    }
    fsync_path(target, true);
  } catch (...) {
    for (std::size_t i = removed; i-- > 0;)
      ::rename((backup / stale[i]).c_str(), (target / stale[i]).c_str());
    for (std::size_t i = moved; i-- > 0;) {
      const fs::path dst = target / names[i];
      if (had_old[i])
        ::rename((backup / names[i]).c_str(), dst.c_str());
      else
        ::unlink(dst.c_str());
    }
    scratch.emergency().end_commit();
    throw;
  }
  scratch.emergency().end_commit();
}

// The folder `target` as it is now: true if it is a folder (or a symlink to one), false if
// nothing is there. @throws InputError for anything else.
bool existing_folder(const fs::path& target) {
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(target, ec);
  if (ec && ec != std::errc::no_such_file_or_directory) fail("inspect", target, ec.value());
  if (!fs::exists(st)) return false;
  const bool dir =
      fs::is_symlink(st) ? fs::is_directory(fs::status(target, ec)) : fs::is_directory(st);
  if (!dir) fail("use as a folder (it is a file)", target, ENOTDIR);
  return true;
}

}  // namespace

void start_figure_thread() noexcept {
  if (g_figure_thread.load(std::memory_order_acquire) != nullptr) return;
  g_figure_thread.store(FigureThread::start(), std::memory_order_release);
}

void warm_up_figures() noexcept {
  // Not enter_helper_thread(): without the figures' thread this runs on the caller's thread,
  // which may be the one that takes the asynchronous signals (the figures' thread has entered).
  const auto warm_up = [] {
    try {
      warm_up_plplot();
    } catch (...) {
    }
  };
  if (FigureThread* const t = figure_thread()) {
    try {
      t->post(warm_up);
    } catch (...) {
      // no memory for the job: the first figure does the warm-up itself
    }
  } else {
    warm_up();
  }
}

void wait_for_figure_thread() noexcept {
  if (FigureThread* const t = figure_thread()) t->wait_idle();
}

void check_output_directory(const std::string& directory) {
  if (directory.empty()) throw InputError("output folder: the path is empty");
  std::error_code ec;
  fs::path lexical = fs::absolute(fs::path(directory), ec);
  if (ec) lexical = fs::path(directory);
  lexical = lexical.lexically_normal();
  const bool lexical_root = lexical.has_root_directory() && lexical == lexical.root_path();
  const fs::path real = fs::canonical(fs::path(directory), ec);  // symlinks resolved, if it exists
  const bool real_root = !ec && real == real.root_path();
  if (lexical_root || real_root)
    throw InputError(fmt::format(
        "output folder '{}': refusing to write into the file system root; choose a folder "
        "below it",
        directory));
}

WrittenOutputs write_design_outputs(const SpecFile& spec, const DesignResult& result,
                                    const OutputOptions& options,
                                    const VerificationReport* verification) {
  check_output_directory(options.directory);
  const fs::path dir = fs::path(options.directory).lexically_normal();
  const fs::path target = dir.has_filename() ? dir : dir.parent_path();  // "out/x/" -> "out/x"

  // The figures are drawn in memory beside everything else here, from the start, on the
  // figures' thread (start_figure_thread()) or a helper thread. `drawn_done` is declared before
  // `scratch`, so on an exception the temporary folder is removed first and then the drawing,
  // which touches no file, is waited for. The step figure's responses are this thread's first
  // work, while the drawing thread draws the servo sweep and the spec values (on a helper
  // thread of their own they came 1-2 ms later: a new thread's heap and a core shared with
  // the texts below).
  std::shared_future<StepFigureData> step;  // destroyed after `drawn`, which uses it
  std::future<std::vector<Entry>> drawn;
  const FinishedBeforeReturn<std::vector<Entry>> drawn_done{drawn};
  // Destroyed before the wait above: unsatisfied (it never is), it would release the drawing
  // with broken_promise instead of leaving it waiting.
  std::promise<StepFigureData> step_data;
  if (options.figures) {
    step = step_data.get_future().share();
    drawn = on_figure_thread([&spec, &result, verification, &step] {
      return draw_figures(spec, result, verification, step);
    });
    try {
      step_data.set_value(step_figure_data(spec, result));
    } catch (...) {
      step_data.set_exception(std::current_exception());
    }
  }

  // Every text that can fail to build is built before anything touches the disk.
  std::vector<Entry> entries;
  entries.push_back({"design.json", design_json(spec, result, options.tool_version, verification)});
  if (has_kstar(result)) {
    entries.push_back({"gains.json", gains_json(spec, result)});
    entries.push_back({"gains.h", gains_header(spec, result)});
  }

  const bool existed = existing_folder(target);
  Scratch scratch;
  fs::path tmp;
  if (existed) {
    tmp = make_fresh_dir((target / fmt::format(".ccs-tmp-{}", ::getpid())).string());
    scratch.set_tmp(tmp);
  } else {
    // Parents the tool creates (e.g. "out/" of the default "out/<design>") are removed again on
    // failure; an existing ancestor is never touched.
    const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
    std::vector<fs::path> missing;
    std::error_code ec;
    for (fs::path p = parent; !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
      missing.insert(missing.begin(), p);
      if (p == p.parent_path()) break;
    }
    for (const fs::path& p : missing) {
      if (::mkdir(p.c_str(), 0777) != 0 && errno != EEXIST) fail("create", p, errno);
      scratch.add_parent(p);
    }
    tmp = make_fresh_dir(fmt::format("{}.tmp-{}", target.string(), ::getpid()));
    scratch.set_tmp(tmp);
  }

  // Every file is written with its write-back started, and all are synced together at the end,
  // the manifest with them: the first fsync commits the journal for all, the others find their
  // data written. (Syncing the text files while the figures were drawn, and the manifest after
  // the rest, cost three journal commits; once the figures took less time than the texts, the
  // early syncs were on the critical path: 0.5 ms of the paper's case.)
  for (const Entry& e : entries) write_new_file(tmp / e.name, e.text, false);
  std::vector<std::string> figure_files;
  if (drawn.valid()) {
    for (Entry& f : drawn.get()) {
      write_new_file(tmp / f.name, f.text, false);
      figure_files.push_back(f.name);
      entries.push_back(std::move(f));
    }
  }
  entries.push_back(
      {"report.md", report_markdown(spec, result, options, figure_files, verification)});
  write_new_file(tmp / "report.md", entries.back().text, false);

  // The manifest names this run's files only; it is moved into place last.
  std::vector<ManifestEntry> manifest;
  for (const Entry& e : entries) {
    manifest.push_back({e.name, sha256_hex(e.text)});
  }
  write_new_file(tmp / kManifestName, manifest_text(manifest), false);
  for (const Entry& e : entries) fsync_path(tmp / e.name, false);
  fsync_path(tmp / kManifestName, false);
  fsync_path(tmp, true);

  WrittenOutputs out;
  out.directory = options.directory;
  std::vector<std::string> names;
  for (const Entry& e : entries) {
    out.files.push_back((target / e.name).string());
    names.push_back(e.name);
  }
  names.push_back(kManifestName);

  if (!existed) {
    call_hook("rename", target);
    scratch.emergency().begin_commit();
    if (::rename(tmp.c_str(), target.c_str()) == 0) {
      scratch.keep_all();  // the temporary folder is the output folder now
      scratch.emergency().end_commit();
      const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
      fsync_path(parent, true);
      return out;
    }
    const int err = errno;
    scratch.emergency().end_commit();
    // Another run created the folder in the meantime: join it like any existing folder (from
    // the sibling temporary folder, on the same file system), under its lock.
    if ((err != EEXIST && err != ENOTEMPTY) || !existing_folder(target))
      fail("move the finished folder into place as", target, err);
  }
  commit_into_existing(tmp, target, names, scratch);
  return out;  // the Scratch removes the temporary folder and the old versions
}

}  // namespace ccs

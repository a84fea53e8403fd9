#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>

#include "plant_models/errors.h"
#include "reports/report_util.h"
#include "reports/reports.h"
#include "reports/write_hook.h"
#include "tests/common/sanitizers.h"

namespace reports_test {
const ccs::SpecFile& spec_of(const std::string& which);
const ccs::DesignResult& result_of(const std::string& which);
std::string make_temp_dir();
std::string read_file(const std::string& path);
void write_file(const std::string& path, const std::string& text);
}  // namespace reports_test

using namespace ccs;
using namespace reports_test;
namespace fs = std::filesystem;

namespace {

struct InjectedFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Installs a hook for the test's lifetime: throws at the n-th call of the given stage.
struct FailAt {
  int calls = 0;
  FailAt(std::string stage, int n) {
    reports_detail::set_write_hook([this, stage, n](std::string_view s, const std::string& path) {
      if (s != stage) return;
      if (++calls == n) throw InjectedFailure("injected failure at " + std::string(s) + " " + path);
    });
  }
  ~FailAt() { reports_detail::set_write_hook({}); }
};

OutputOptions options_for(const std::string& dir, bool figures = false) {
  OutputOptions o;
  o.directory = dir;
  o.figures = figures;
  o.tool_version = "test";
  o.command_line = "synthesize mix.toml -o " + dir;
  return o;
}

std::vector<std::string> entries(const std::string& dir) {
  std::vector<std::string> v;
  for (const auto& e : fs::directory_iterator(dir)) v.push_back(e.path().filename().string());
  std::sort(v.begin(), v.end());
  return v;
}

// The manifest write_design_outputs keeps in the folder: name -> SHA-256.
std::map<std::string, std::string> manifest_of(const std::string& dir) {
  std::map<std::string, std::string> m;
  std::istringstream in(read_file(dir + "/.ccsynth-outputs"));
  std::string line;
  while (std::getline(in, line)) {
    REQUIRE(line.size() > 66);
    CHECK(line.substr(64, 2) == "  ");
    m[line.substr(66)] = line.substr(0, 64);
  }
  return m;
}

std::vector<std::string> names_of(const std::map<std::string, std::string>& m) {
  std::vector<std::string> v;
  for (const auto& [name, hash] : m) v.push_back(name);
  return v;
}

// Every regular file of the folder with its bytes (hidden ones included).
std::map<std::string, std::string> snapshot(const std::string& dir) {
  std::map<std::string, std::string> m;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) m[e.path().filename().string()] = read_file(e.path().string());
  return m;
}

// Runs `body` in a child process, as `synthesize` runs: the default signal actions (Catch2's
// own handlers, which write_design_outputs leaves alone, are reset), no core files. Returns the
// wait status; the child exits 0 when `body` returns, 100 when it throws.
int in_child(const std::function<void()>& body) {
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    const struct rlimit no_core { 0, 0 };
    ::setrlimit(RLIMIT_CORE, &no_core);
    for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT})
      std::signal(sig, SIG_DFL);
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    try {
      body();
    } catch (...) {
      ::_exit(100);
    }
    ::_exit(0);
  }
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  return status;
}

// A hook that runs `action` at the n-th call of `stage` (in the child process of in_child).
void act_at(const std::string& stage, int n, std::function<void()> action) {
  auto calls = std::make_shared<int>(0);
  reports_detail::set_write_hook([=](std::string_view s, const std::string&) {
    if (s == stage && ++*calls == n) action();
  });
}

bool killed_by(int status, int sig) { return WIFSIGNALED(status) && WTERMSIG(status) == sig; }

}  // namespace

TEST_CASE("write_design_outputs creates a new folder as a whole and leaves no temporary folder") {
  const std::string root = make_temp_dir();
  const std::string dir = root + "/out/mix";  // "out" does not exist yet
  const WrittenOutputs w = write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir));
  CHECK(w.directory == dir);
  CHECK(entries(dir) == std::vector<std::string>{".ccsynth-outputs", "design.json", "gains.h",
                                                 "gains.json", "report.md"});
  CHECK(entries(root + "/out") == std::vector<std::string>{"mix"});
  CHECK(w.files.size() == 4);
  for (const auto& f : w.files) CHECK(fs::is_regular_file(f));
  CHECK(read_file(dir + "/design.json") == design_json(spec_of("mix"), result_of("mix"), "test"));
  CHECK(read_file(dir + "/gains.json") == gains_json(spec_of("mix"), result_of("mix")));
  CHECK(read_file(dir + "/gains.h") == gains_header(spec_of("mix"), result_of("mix")));
  CHECK(read_file(dir + "/report.md") ==
        report_markdown(spec_of("mix"), result_of("mix"), options_for(dir), {}));
  fs::remove_all(root);
}

TEST_CASE(
    "write_design_outputs into an existing folder replaces its own files and keeps foreign ones") {
  const std::string dir = make_temp_dir();
  write_file(dir + "/notes.txt", "mine, not the tool's\n");
  write_file(dir + "/design.json", "old design\n");
  struct stat before {};
  REQUIRE(::stat((dir + "/notes.txt").c_str(), &before) == 0);
  const WrittenOutputs w = write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir));
  CHECK(read_file(dir + "/notes.txt") == "mine, not the tool's\n");
  struct stat after {};
  REQUIRE(::stat((dir + "/notes.txt").c_str(), &after) == 0);
  CHECK(after.st_ino == before.st_ino);
  CHECK(after.st_mtim.tv_nsec == before.st_mtim.tv_nsec);
  CHECK(read_file(dir + "/design.json") == design_json(spec_of("mix"), result_of("mix"), "test"));
  CHECK(entries(dir) == std::vector<std::string>{".ccsynth-outputs", "design.json", "gains.h",
                                                 "gains.json", "notes.txt", "report.md"});
  fs::remove_all(dir);
}

TEST_CASE(
    "a failure while writing a new folder leaves no folder, no temporary folder, no created "
    "parents") {
  const std::string root = make_temp_dir();
  const std::string dir = root + "/out/mix";
  {
    FailAt fail("write", 3);  // after design.json and gains.json are in the temporary folder
    CHECK_THROWS_AS(write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir)),
                    InjectedFailure);
    CHECK(fail.calls == 3);
  }
  CHECK(entries(root).empty());
  {
    FailAt fail("rename", 1);  // everything written, the final rename of the folder fails
    CHECK_THROWS_AS(write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir)),
                    InjectedFailure);
  }
  CHECK(entries(root).empty());
  fs::remove_all(root);
}

TEST_CASE(
    "a failure half-way through the renames into an existing folder restores the old versions") {
  const std::string dir = make_temp_dir();
  write_file(dir + "/notes.txt", "foreign\n");
  write_file(dir + "/design.json", "old design\n");
  write_file(dir + "/gains.json", "old gains\n");
  {
    FailAt fail("rename", 2);  // design.json is replaced, then gains.json fails
    CHECK_THROWS_AS(write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir)),
                    InjectedFailure);
  }
  CHECK(entries(dir) == std::vector<std::string>{"design.json", "gains.json", "notes.txt"});
  CHECK(read_file(dir + "/design.json") == "old design\n");
  CHECK(read_file(dir + "/gains.json") == "old gains\n");
  CHECK(read_file(dir + "/notes.txt") == "foreign\n");
  {
    FailAt fail("write", 1);  // fails before any file is complete
    CHECK_THROWS_AS(write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir)),
                    InjectedFailure);
  }
  CHECK(entries(dir) == std::vector<std::string>{"design.json", "gains.json", "notes.txt"});
  fs::remove_all(dir);
}

TEST_CASE("write_design_outputs throws InputError naming a path that cannot be a folder") {
  const std::string root = make_temp_dir();
  write_file(root + "/plain_file", "x");
  CHECK_THROWS_AS(
      write_design_outputs(spec_of("mix"), result_of("mix"), options_for(root + "/plain_file")),
      InputError);
  CHECK_THROWS_WITH(
      write_design_outputs(spec_of("mix"), result_of("mix"), options_for(root + "/plain_file/out")),
      Catch::Contains(root + "/plain_file"));
  CHECK_THROWS_AS(write_design_outputs(spec_of("mix"), result_of("mix"), options_for("")),
                  InputError);
  CHECK(entries(root) == std::vector<std::string>{"plain_file"});
  CHECK(read_file(root + "/plain_file") == "x");
  fs::remove_all(root);
}

TEST_CASE("write_design_outputs into a read-only folder throws InputError and changes nothing") {
  if (::geteuid() == 0) {
    WARN(
        "running as root: permissions do not stop writes; the failure paths are covered by the "
        "injected-failure tests");
    return;
  }
  const std::string dir = make_temp_dir();
  write_file(dir + "/design.json", "old\n");
  REQUIRE(::chmod(dir.c_str(), 0555) == 0);
  CHECK_THROWS_AS(write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir)),
                  InputError);
  REQUIRE(::chmod(dir.c_str(), 0755) == 0);
  CHECK(entries(dir) == std::vector<std::string>{"design.json"});
  CHECK(read_file(dir + "/design.json") == "old\n");
  fs::remove_all(dir);
}

TEST_CASE("without a K* only design.json and report.md are written") {
  const std::string root = make_temp_dir();
  const WrittenOutputs w = write_design_outputs(spec_of("unstable"), result_of("unstable"),
                                                options_for(root + "/u", true));
  CHECK(entries(root + "/u") ==
        std::vector<std::string>{".ccsynth-outputs", "design.json", "report.md"});
  CHECK(w.files.size() == 2);
  fs::remove_all(root);
}

TEST_CASE("with figures the SVG files are written and embedded in the report") {
  const std::string root = make_temp_dir();
  const WrittenOutputs w =
      write_design_outputs(spec_of("mix"), result_of("mix"), options_for(root + "/f", true));
  CHECK(entries(root + "/f") == std::vector<std::string>{".ccsynth-outputs", "design.json",
                                                         "gains.h", "gains.json", "report.md",
                                                         "servo_sweep.svg", "spec_values.svg",
                                                         "step_response.svg"});
  const std::string report = read_file(root + "/f/report.md");
  CHECK(report.find("](step_response.svg)") != std::string::npos);
  CHECK(report.find("](spec_values.svg)") != std::string::npos);
  CHECK(report.find("](servo_sweep.svg)") != std::string::npos);
  for (const char* f : {"/f/step_response.svg", "/f/spec_values.svg", "/f/servo_sweep.svg"}) {
    const std::string svg = read_file(root + f);
    CHECK(svg.find("<svg") != std::string::npos);
    CHECK(svg.find("</svg>") != std::string::npos);
  }
  fs::remove_all(root);
}

TEST_CASE(
    "a rerun that writes fewer files removes the earlier design's extra files, never the user's "
    "own or changed ones") {
  const std::string dir = make_temp_dir();
  write_file(dir + "/notes.txt", "mine\n");
  (void)write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir, true));
  REQUIRE(entries(dir) == std::vector<std::string>{".ccsynth-outputs", "design.json", "gains.h",
                                                   "gains.json", "notes.txt", "report.md",
                                                   "servo_sweep.svg", "spec_values.svg",
                                                   "step_response.svg"});
  const auto first = manifest_of(dir);
  CHECK(names_of(first) == std::vector<std::string>{"design.json", "gains.h", "gains.json",
                                                    "report.md", "servo_sweep.svg",
                                                    "spec_values.svg", "step_response.svg"});
  for (const auto& [name, hash] : first)
    CHECK(reports_detail::sha256_hex(read_file(dir + "/" + name)) == hash);
  write_file(dir + "/gains.json", "{\"edited\": true}\n");  // changed since: the user's now

  // No K*: only design.json and report.md; the old gains, figures must not stay beside them.
  (void)write_design_outputs(spec_of("unstable"), result_of("unstable"), options_for(dir, true));
  CHECK(entries(dir) == std::vector<std::string>{".ccsynth-outputs", "design.json", "gains.json",
                                                 "notes.txt", "report.md"});
  CHECK(read_file(dir + "/notes.txt") == "mine\n");
  CHECK(read_file(dir + "/gains.json") == "{\"edited\": true}\n");
  CHECK(read_file(dir + "/design.json") ==
        design_json(spec_of("unstable"), result_of("unstable"), "test"));
  CHECK(names_of(manifest_of(dir)) == std::vector<std::string>{"design.json", "report.md"});

  // A manifest line naming a file the tool did not write (or a path) removes nothing.
  write_file(dir + "/.ccsynth-outputs",
             read_file(dir + "/.ccsynth-outputs") + reports_detail::sha256_hex("mine\n") +
                 "  ../notes.txt\n" + std::string(64, 'g') + "  notes.txt\n");
  (void)write_design_outputs(spec_of("unstable"), result_of("unstable"), options_for(dir));
  CHECK(read_file(dir + "/notes.txt") == "mine\n");
  fs::remove_all(dir);
}

TEST_CASE("a failure while removing the earlier design's files puts the folder back as it was") {
  const std::string dir = make_temp_dir();
  write_file(dir + "/notes.txt", "foreign\n");
  (void)write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir, true));
  const auto before = snapshot(dir);
  const auto names_before = entries(dir);
  {
    FailAt fail("remove", 2);  // the new files are in place, one old file is removed already
    CHECK_THROWS_AS(
        write_design_outputs(spec_of("unstable"), result_of("unstable"), options_for(dir, true)),
        InjectedFailure);
    CHECK(fail.calls == 2);
  }
  CHECK(entries(dir) == names_before);
  CHECK(snapshot(dir) == before);
  fs::remove_all(dir);
}

TEST_CASE("write_design_outputs refuses the file system root and writes nothing") {
  CHECK_THROWS_WITH(write_design_outputs(spec_of("mix"), result_of("mix"), options_for("/")),
                    Catch::Contains("file system root"));
  CHECK_THROWS_AS(check_output_directory("/"), InputError);
  CHECK_THROWS_AS(check_output_directory("//"), InputError);
  CHECK_THROWS_AS(check_output_directory("/tmp/.."), InputError);
  const std::string root = make_temp_dir();
  REQUIRE(::symlink("/", (root + "/to_root").c_str()) == 0);
  CHECK_THROWS_AS(check_output_directory(root + "/to_root"), InputError);
  CHECK_THROWS_AS(check_output_directory(root + "/to_root/tmp/.."), InputError);
  CHECK_NOTHROW(check_output_directory(root + "/out"));
  CHECK_NOTHROW(check_output_directory(root));
  fs::remove_all(root);
}

TEST_CASE("a run into a folder waits while another run holds the folder's lock") {
  const std::string dir = make_temp_dir();
  (void)write_design_outputs(spec_of("unstable"), result_of("unstable"), options_for(dir));
  const std::string old_design = read_file(dir + "/design.json");
  // Designed before the fork: a forked child must not start a solver (LAPACK's thread pool does
  // not survive a fork).
  (void)spec_of("mix"), (void)result_of("mix");
  // Hold the lock as a concurrent run would: flock on the lock file in the folder.
  const std::string lock = dir + "/.ccsynth-lock";
  const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
  REQUIRE(fd >= 0);
  REQUIRE(::flock(fd, LOCK_EX) == 0);
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    // The inherited descriptor shares the parent's lock (flock locks belong to the open file
    // description): only the parent may hold it.
    ::close(fd);
    try {
      (void)write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir));
    } catch (...) {
      ::_exit(100);
    }
    ::_exit(0);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  int status = 0;
  CHECK(::waitpid(pid, &status, WNOHANG) == 0);  // still waiting for the lock
  CHECK(read_file(dir + "/design.json") == old_design);
  // Release as a run does: remove the lock file, then unlock.
  REQUIRE(::unlink(lock.c_str()) == 0);
  ::close(fd);
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  CHECK((WIFEXITED(status) && WEXITSTATUS(status) == 0));
  CHECK(read_file(dir + "/design.json") == design_json(spec_of("mix"), result_of("mix"), "test"));
  CHECK(entries(dir) == std::vector<std::string>{".ccsynth-outputs", "design.json", "gains.h",
                                                 "gains.json", "report.md"});
  fs::remove_all(dir);
}

TEST_CASE("concurrent runs into one folder leave one whole design, never a mix of two") {
  const std::string dir = make_temp_dir();
  (void)spec_of("mix"), (void)result_of("mix"), (void)result_of("unstable");  // before fork
  for (int round = 0; round < 4; ++round) {
    std::fflush(nullptr);
    std::vector<pid_t> pids;
    for (const char* which : {"mix", "unstable", "mix", "unstable"}) {
      const pid_t pid = ::fork();
      REQUIRE(pid >= 0);
      if (pid == 0) {
        try {
          (void)write_design_outputs(spec_of(which), result_of(which), options_for(dir, true));
        } catch (...) {
          ::_exit(100);
        }
        ::_exit(0);
      }
      pids.push_back(pid);
    }
    for (const pid_t pid : pids) {
      int status = 0;
      REQUIRE(::waitpid(pid, &status, 0) == pid);
      CHECK((WIFEXITED(status) && WEXITSTATUS(status) == 0));
    }
    INFO("round " << round);
    const auto manifest = manifest_of(dir);
    std::vector<std::string> listed = names_of(manifest);
    listed.insert(listed.begin(), ".ccsynth-outputs");
    CHECK(entries(dir) == listed);  // no leftover of the other design, no temporary folder
    for (const auto& [name, hash] : manifest)
      CHECK(reports_detail::sha256_hex(read_file(dir + "/" + name)) == hash);
    const std::string design = read_file(dir + "/design.json");
    const bool mix = design == design_json(spec_of("mix"), result_of("mix"), "test");
    CHECK((mix || design == design_json(spec_of("unstable"), result_of("unstable"), "test")));
    CHECK(fs::exists(dir + "/gains.h") == mix);
  }
  fs::remove_all(dir);
}

TEST_CASE(
    "SIGTERM while a new folder is written removes the temporary folder and the created "
    "parents") {
  const std::string root = make_temp_dir();
  const std::string dir = root + "/out/mix";
  const int status = in_child([&] {
    act_at("write", 2, [] { ::raise(SIGTERM); });
    (void)write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir, true));
  });
  CHECK(killed_by(status, SIGTERM));
  CHECK(entries(root).empty());
  fs::remove_all(root);
}

TEST_CASE(
    "a crash or an abort while writing into an existing folder removes the temporary folder and "
    "leaves the old files") {
  for (const int sig : {SIGSEGV, SIGABRT, SIGHUP}) {
    INFO("signal " << sig);
    const std::string dir = make_temp_dir();
    write_file(dir + "/notes.txt", "foreign\n");
    (void)write_design_outputs(spec_of("unstable"), result_of("unstable"), options_for(dir));
    const auto before = snapshot(dir);
    const auto names_before = entries(dir);
    const int status = in_child([&] {
      act_at("write", 3, [sig] { ::raise(sig); });
      (void)write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir, true));
    });
    CHECK(killed_by(status, sig));
    CHECK(entries(dir) == names_before);
    CHECK(snapshot(dir) == before);
    fs::remove_all(dir);
  }
}

TEST_CASE(
    "SIGINT during the final renames takes effect after them: the folder holds the whole new "
    "design and no temporary folder or lock") {
  const std::string dir = make_temp_dir();
  (void)write_design_outputs(spec_of("unstable"), result_of("unstable"), options_for(dir));
  const int status = in_child([&] {
    act_at("rename", 2, [] { ::raise(SIGINT); });
    (void)write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir));
  });
  CHECK(killed_by(status, SIGINT));
  CHECK(entries(dir) == std::vector<std::string>{".ccsynth-outputs", "design.json", "gains.h",
                                                 "gains.json", "report.md"});
  CHECK(read_file(dir + "/design.json") == design_json(spec_of("mix"), result_of("mix"), "test"));
  fs::remove_all(dir);
}

TEST_CASE("exit() while writing (PLplot exits on a fatal error) removes the temporary folder") {
  const std::string root = make_temp_dir();
  const int status = in_child([&] {
    act_at("write", 1, [] { std::exit(3); });
    (void)write_design_outputs(spec_of("mix"), result_of("mix"), options_for(root + "/x"));
  });
  CHECK((WIFEXITED(status) && WEXITSTATUS(status) == 3));
  CHECK(entries(root).empty());
  fs::remove_all(root);
}

// The figures' thread (start_figure_thread()) is the process's from its start to its end, so
// each of these runs in a child process of its own (in_child) and reports by its exit status.
TEST_CASE(
    "on the figures' thread write_design_outputs writes the same bytes as on helper threads, and "
    "a failed write leaves no folder and the thread drawing on") {
  const std::string root = make_temp_dir();
  OutputOptions a = options_for(root + "/a", true), b = options_for(root + "/b", true),
                c = options_for(root + "/c", true), d = options_for(root + "/d", true);
  b.command_line = c.command_line = d.command_line = a.command_line;
  (void)spec_of("mix"), (void)result_of("mix");  // designed before the fork (see above)
  const int status = in_child([&] {
    ::alarm(120);  // a job that never runs hangs instead of failing: end the child then
    (void)write_design_outputs(spec_of("mix"), result_of("mix"), a);  // helper threads
    ccs::start_figure_thread();
    ccs::warm_up_figures();
    (void)write_design_outputs(spec_of("mix"), result_of("mix"), b);
    {
      FailAt fail("write", 2);  // while the figures are being drawn on the figures' thread
      bool threw = false;
      try {
        (void)write_design_outputs(spec_of("mix"), result_of("mix"), c);
      } catch (const InjectedFailure&) {
        threw = true;
      }
      if (!threw) ::_exit(11);
    }
    (void)write_design_outputs(spec_of("mix"), result_of("mix"), d);
    ccs::wait_for_figure_thread();
  });
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  const auto sa = snapshot(root + "/a"), sb = snapshot(root + "/b"), sd = snapshot(root + "/d");
  CHECK(sa.size() == 8);  // 3 figures, report, design.json, gains.json, gains.h, manifest
  CHECK(sb == sa);
  CHECK(sd == sa);
  CHECK(entries(root) == std::vector<std::string>{"a", "b", "d"});  // c: nothing, no temporary
  fs::remove_all(root);
}

TEST_CASE("in a fork of the process that started the figures' thread the figures are still drawn") {
  if (ccs_test::kUnderThreadSanitizer) {
    WARN("ThreadSanitizer does not support new threads in the child of a multi-threaded fork");
    return;
  }
  const std::string root = make_temp_dir();
  const OutputOptions a = options_for(root + "/a", true);
  (void)spec_of("mix"), (void)result_of("mix");  // designed before the fork (see above)
  const int status = in_child([&] {
    ::alarm(120);  // without the fork check the grandchild waits for a thread it does not have
    ccs::start_figure_thread();
    ccs::warm_up_figures();
    ccs::wait_for_figure_thread();
    // The grandchild has the figures' thread's memory but not the thread: it must not wait for
    // it (a wait would never end) and draws on helper threads instead.
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    if (pid < 0) ::_exit(12);
    if (pid == 0) {
      try {
        (void)write_design_outputs(spec_of("mix"), result_of("mix"), a);
        ccs::wait_for_figure_thread();
      } catch (...) {
        ::_exit(13);
      }
      ::_exit(0);
    }
    int st = 0;
    if (::waitpid(pid, &st, 0) != pid || !WIFEXITED(st)) ::_exit(14);
    ::_exit(WEXITSTATUS(st));
  });
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
  CHECK(entries(root + "/a").size() == 8);
  fs::remove_all(root);
}

TEST_CASE(
    "warm_up_figures without the figures' thread leaves the calling thread's signal mask alone") {
  // The thread that calls it may be the one that takes SIGINT and SIGTERM (synthesize's main
  // thread when no thread could be started): blocking them there would lose them for the run.
  const int status = in_child([] {
    ccs::warm_up_figures();
    sigset_t now;
    if (::pthread_sigmask(SIG_BLOCK, nullptr, &now) != 0) ::_exit(21);
    for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT})
      if (sigismember(&now, sig) == 1) ::_exit(22);
  });
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}

#include <sys/stat.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "plant_models/errors.h"
#include "reports/reports.h"
#include "reports/write_hook.h"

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

}  // namespace

TEST_CASE("write_design_outputs creates a new folder as a whole and leaves no temporary folder") {
  const std::string root = make_temp_dir();
  const std::string dir = root + "/out/mix";  // "out" does not exist yet
  const WrittenOutputs w = write_design_outputs(spec_of("mix"), result_of("mix"), options_for(dir));
  CHECK(w.directory == dir);
  CHECK(entries(dir) ==
        std::vector<std::string>{"design.json", "gains.h", "gains.json", "report.md"});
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
  CHECK(entries(dir) ==
        std::vector<std::string>{"design.json", "gains.h", "gains.json", "notes.txt", "report.md"});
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
  CHECK(entries(root + "/u") == std::vector<std::string>{"design.json", "report.md"});
  CHECK(w.files.size() == 2);
  fs::remove_all(root);
}

TEST_CASE("with figures the SVG files are written and embedded in the report") {
  const std::string root = make_temp_dir();
  const WrittenOutputs w =
      write_design_outputs(spec_of("mix"), result_of("mix"), options_for(root + "/f", true));
  CHECK(entries(root + "/f") == std::vector<std::string>{"design.json", "gains.h", "gains.json",
                                                         "report.md", "spec_values.svg",
                                                         "step_response.svg"});
  const std::string report = read_file(root + "/f/report.md");
  CHECK(report.find("](step_response.svg)") != std::string::npos);
  CHECK(report.find("](spec_values.svg)") != std::string::npos);
  for (const char* f : {"/f/step_response.svg", "/f/spec_values.svg"}) {
    const std::string svg = read_file(root + f);
    CHECK(svg.find("<svg") != std::string::npos);
    CHECK(svg.find("</svg>") != std::string::npos);
  }
  fs::remove_all(root);
}

#include <sys/wait.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "reports/reports.h"

namespace reports_test {
const ccs::SpecFile& spec_of(const std::string& which);
const ccs::DesignResult& result_of(const std::string& which);
std::string make_temp_dir();
std::string read_file(const std::string& path);
void write_file(const std::string& path, const std::string& text);
}  // namespace reports_test

using namespace ccs;
using namespace reports_test;

namespace {

// Removes a test's temporary folder on every way out of the test (a failed REQUIRE included),
// unless CCS_KEEP is set (to look at what the compiler was given).
struct RemovedAtExit {
  std::string dir;
  ~RemovedAtExit() {
    std::error_code ec;
    if (!std::getenv("CCS_KEEP")) std::filesystem::remove_all(dir, ec);
  }
};

// Every "static const double name[...] ... = { ... };" of the header, parsed back.
std::map<std::string, std::vector<double>> parse_arrays(const std::string& header) {
  std::map<std::string, std::vector<double>> out;
  const std::regex array_re(
      R"(static const double (\w+)\[[^\]]*\] CCS_KSTAR_MAYBE_UNUSED = \{([^}]*)\};)");
  const std::regex comment_re(R"(/\*[^*]*\*/)");
  for (auto it = std::sregex_iterator(header.begin(), header.end(), array_re);
       it != std::sregex_iterator(); ++it) {
    std::string body = std::regex_replace((*it)[2].str(), comment_re, " ");
    std::vector<double> v;
    std::stringstream ss(body);
    std::string item;
    while (std::getline(ss, item, ',')) {
      if (item.find_first_not_of(" \n\t") == std::string::npos) continue;
      char* end = nullptr;
      v.push_back(std::strtod(item.c_str(), &end));
      CHECK(std::string(end).find_first_not_of(" \n\t") == std::string::npos);
    }
    out[(*it)[1].str()] = v;
  }
  return out;
}

void check_row_major(const std::vector<double>& parsed, const Eigen::MatrixXd& M,
                     const char* name) {
  INFO(name);
  REQUIRE(parsed.size() == static_cast<std::size_t>(M.size()));
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index k = 0; k < M.cols(); ++k) {
      const double want = M(i, k), got = parsed[static_cast<std::size_t>(i * M.cols() + k)];
      CHECK(std::abs(got - want) <= 1e-15 * std::abs(want));
    }
}

int run(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

const char* const kUseEverything = R"(#include <stdio.h>
#include "gains.h"
static void dump(const char *name, const double *a, int n) {
  int i;
  printf("%s", name);
  for (i = 0; i < n; ++i) printf(" %.17g", a[i]);
  printf("\n");
}
int main(void) {
  double x[CCS_KSTAR_NX > 0 ? CCS_KSTAR_NX : 1] = {0};
  double y[CCS_KSTAR_NY];
  double u[CCS_KSTAR_NU];
  int k, i;
  printf("dims %d %d %d %.17g %.17g\n", CCS_KSTAR_NX, CCS_KSTAR_NY, CCS_KSTAR_NU, CCS_KSTAR_SAMPLE_TIME,
         ccs_kstar_sample_time);
#if CCS_KSTAR_NX > 0
  dump("Ad", ccs_kstar_Ad, CCS_KSTAR_NX * CCS_KSTAR_NX);
  dump("Bd", ccs_kstar_Bd, CCS_KSTAR_NX * CCS_KSTAR_NY);
  dump("Cd", ccs_kstar_Cd, CCS_KSTAR_NU * CCS_KSTAR_NX);
  dump("A", ccs_kstar_A, CCS_KSTAR_NX * CCS_KSTAR_NX);
  dump("B", ccs_kstar_B, CCS_KSTAR_NX * CCS_KSTAR_NY);
  dump("C", ccs_kstar_C, CCS_KSTAR_NU * CCS_KSTAR_NX);
#endif
  dump("Dd", ccs_kstar_Dd, CCS_KSTAR_NU * CCS_KSTAR_NY);
  dump("D", ccs_kstar_D, CCS_KSTAR_NU * CCS_KSTAR_NY);
  for (k = 0; k < 8; ++k) {
    for (i = 0; i < CCS_KSTAR_NY; ++i) y[i] = 1e-6 * (1 + i) * (k % 3 + 1) * (i % 2 ? -1.0 : 1.0);
    ccs_kstar_step(x, y, u);
    dump("u", u, CCS_KSTAR_NU);
  }
  return 0;
}
)";

// Compiles the header with the system C compiler in strict C99 and runs a program that uses
// every symbol; checks the arrays (from the header text and from the program) and the servo
// step against the discrete K* simulated here.
void check_header_compiles_and_runs(const SpecFile& spec, const DesignResult& r) {
  const std::string h = gains_header(spec, r);
  const std::string dir = make_temp_dir();
  const RemovedAtExit cleanup{dir};
  write_file(dir + "/gains.h", h);
  write_file(dir + "/main.c", kUseEverything);
  write_file(dir + "/unused.c", "#include \"gains.h\"\nint main(void) { return 0; }\n");
  const std::string flags = "cc -std=c99 -Wall -Wextra -Werror -pedantic -I" + dir;
  INFO(read_file(dir + "/gains.h"));
  REQUIRE(run(flags + " -o " + dir + "/prog " + dir + "/main.c 2> " + dir + "/cc.log") == 0);
  INFO(read_file(dir + "/cc.log"));
  // Including it without using anything must not warn either (unused static arrays).
  CHECK(run(flags + " -o " + dir + "/unused " + dir + "/unused.c 2>> " + dir + "/cc.log") == 0);
  CHECK(run("cc -std=c99 -Wall -Wextra -Werror -fsyntax-only -I" + dir + " " + dir +
            "/unused.c 2>> " + dir + "/cc.log") == 0);
  REQUIRE(run(dir + "/prog > " + dir + "/out.txt") == 0);

  const StateSpace& Kc = r.combined.K_star;
  const StateSpace& Kd = r.combined.K_star_discrete;
  const auto arrays = parse_arrays(h);
  if (Kc.n_states() > 0) {
    check_row_major(arrays.at("ccs_kstar_Ad"), Kd.A, "Ad");
    check_row_major(arrays.at("ccs_kstar_Bd"), Kd.B, "Bd");
    check_row_major(arrays.at("ccs_kstar_Cd"), Kd.C, "Cd");
    check_row_major(arrays.at("ccs_kstar_A"), Kc.A, "A");
    check_row_major(arrays.at("ccs_kstar_B"), Kc.B, "B");
    check_row_major(arrays.at("ccs_kstar_C"), Kc.C, "C");
  } else {
    CHECK(arrays.count("ccs_kstar_Ad") == 0);
    CHECK(h.find("#define CCS_KSTAR_NX 0") != std::string::npos);
  }
  check_row_major(arrays.at("ccs_kstar_Dd"), Kd.D, "Dd");
  check_row_major(arrays.at("ccs_kstar_D"), Kc.D, "D");

  // The program's output: dims line, arrays, then 8 servo ticks.
  std::stringstream out(read_file(dir + "/out.txt"));
  std::string tag;
  long nx = -1, ny = -1, nu = -1;
  double T = 0, T2 = 0;
  out >> tag >> nx >> ny >> nu >> T >> T2;
  CHECK(tag == "dims");
  CHECK(nx == Kc.n_states());
  CHECK(ny == Kc.n_inputs());
  CHECK(nu == Kc.n_outputs());
  CHECK(T == r.combined.sample_time);
  CHECK(T2 == r.combined.sample_time);
  std::map<std::string, std::vector<double>> printed;
  std::vector<Eigen::VectorXd> u_c;
  std::string line;
  std::getline(out, line);
  while (std::getline(out, line)) {
    std::stringstream ls(line);
    ls >> tag;
    std::vector<double> v;
    double d;
    while (ls >> d) v.push_back(d);
    if (tag == "u")
      u_c.push_back(Eigen::Map<Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size())));
    else
      printed[tag] = v;
  }
  check_row_major(printed.at("Dd"), Kd.D, "printed Dd");
  if (Kc.n_states() > 0) check_row_major(printed.at("Ad"), Kd.A, "printed Ad");

  REQUIRE(u_c.size() == 8);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(Kd.n_states());
  for (int k = 0; k < 8; ++k) {
    Eigen::VectorXd y(ny);
    for (int i = 0; i < ny; ++i) y(i) = 1e-6 * (1 + i) * (k % 3 + 1) * (i % 2 ? -1.0 : 1.0);
    const Eigen::VectorXd u = Kd.C * x + Kd.D * y;
    x = Kd.A * x + Kd.B * y;
    REQUIRE(u_c[static_cast<std::size_t>(k)].size() == nu);
    CHECK((u_c[static_cast<std::size_t>(k)] - u).norm() <= 1e-12 * std::max(u.norm(), 1e-300));
  }
  std::filesystem::remove_all(dir);
}

}  // namespace

TEST_CASE(
    "gains.h of a dynamic K* compiles as strict C99 and its numbers and servo step round-trip") {
  REQUIRE(result_of("mix").combined.K_star.n_states() > 0);
  check_header_compiles_and_runs(spec_of("mix"), result_of("mix"));
}

TEST_CASE("gains.h of a static K* (order 0) compiles without zero-size arrays") {
  REQUIRE(result_of("single").combined.is_static);
  check_header_compiles_and_runs(spec_of("single"), result_of("single"));
}

TEST_CASE("gains.h states the units and the sign convention of the frenet_error plant") {
  const std::string h = gains_header(spec_of("mix"), result_of("mix"));
  CHECK(h.find("#ifndef CCS_KSTAR_GAINS_H") != std::string::npos);
  CHECK(h.find("u = K y") != std::string::npos);
  CHECK(h.find("eps_ddot = -u + d") != std::string::npos);
  CHECK(h.find("x[k+1] = Ad x[k] + Bd y[k]") != std::string::npos);
  CHECK(h.find("eps_t (m)") != std::string::npos);
  CHECK(h.find("eps_dot_n (m/s)") != std::string::npos);
  CHECK(h.find("u_b (m/s^2)") != std::string::npos);
  CHECK(h.find("zero-order hold") != std::string::npos);
}

TEST_CASE(
    "gains.h stays a valid C99 header whatever the names and the spec path hold, and is pure "
    "ASCII") {
  // Each of these broke out of (or warned inside) the header's comments: "*/" ends the comment,
  // "/*" warns (-Wcomment), "?\?/" is a trigraph backslash, a backslash or "?\?/" before a line
  // break splices the next line onto a "*" to form "*/".
  const std::vector<std::string> hostile = {"a*/ int broken; /*",
                                            "back\\slash\\",
                                            "quote\"d",
                                            "new\nline */ x",
                                            "utf8 \xce\xb5_n",
                                            "bad \xff\xfe bytes",
                                            "tri?\?/\n/graph",
                                            "*\\\n/",
                                            "?\?=?\?(?\?)?\?'?\?<?\?>?\?!?\?-",
                                            "/*/*/",
                                            std::string("nul\0byte", 8),
                                            "\x01\x1f\x7f controls"};
  for (const char* which : {"mix", "single"}) {  // a dynamic and a static K*
    INFO(which);
    SpecFile spec = spec_of(which);
    spec.design_name = hostile[0] + hostile[6];
    spec.path = "/tmp/x*/" + hostile[3] + "/spec.toml?\?/";
    // gains.h lists the y and u channels with their units (the z unit of the same name).
    for (std::size_t i = 0; i < spec.plant.y_names.size(); ++i)
      spec.plant.y_names[i] = hostile[i % hostile.size()];
    for (std::size_t i = 0; i < spec.plant.u_names.size(); ++i)
      spec.plant.u_names[i] = hostile[(i + 6) % hostile.size()];
    spec.plant.z_names[0] = spec.plant.y_names[0];
    spec.plant.z_units[0] = "m*/ /*?\?/";
    const std::string h = gains_header(spec, result_of(which));
    CHECK(std::all_of(h.begin(), h.end(), [](char c) {
      return c == '\n' ||
             (static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7f);
    }));
    // One comment closer per comment opener: none comes from the names.
    std::size_t open = 0, close = 0;
    for (std::size_t p = h.find("/*"); p != std::string::npos; p = h.find("/*", p + 1)) ++open;
    for (std::size_t p = h.find("*/"); p != std::string::npos; p = h.find("*/", p + 1)) ++close;
    CHECK(open == close);
    CHECK(h.find("??") == std::string::npos);
    CHECK(h.find("\\\n") == std::string::npos);  // no line ends in a backslash
    CHECK(h.find("utf8 \\xce\\xb5_n") != std::string::npos);
    check_header_compiles_and_runs(spec, result_of(which));
  }
}

TEST_CASE("gains.h exports the structured gain as a second controller that compiles and runs") {
  DesignResult r = result_of("mix");
  StructuredResult st;
  st.form = "diagonal_pd";
  st.K = Eigen::MatrixXd::Zero(3, 6);
  for (int i = 0; i < 3; ++i) st.K(i, i) = 1.5e7 + 1e5 * i, st.K(i, i + 3) = 4.9e4 + 0.125 * i;
  st.meets_all = true;
  r.structured = st;
  const std::string h = gains_header(spec_of("mix"), r);
  check_row_major(parse_arrays(h).at("ccs_structured_K"), st.K, "structured K");
  const std::string dir = make_temp_dir();
  const RemovedAtExit cleanup{dir};
  write_file(dir + "/gains.h", h);
  write_file(dir + "/main.c",
             "#include <stdio.h>\n#include \"gains.h\"\n"
             "int main(void) {\n"
             "  double y[CCS_KSTAR_NY], u[CCS_KSTAR_NU];\n"
             "  int i;\n"
             "  for (i = 0; i < CCS_KSTAR_NY; ++i) y[i] = 1e-7 * (i + 1);\n"
             "  ccs_structured_step(y, u);\n"
             "  for (i = 0; i < CCS_KSTAR_NU; ++i) printf(\"%.17g\\n\", u[i]);\n"
             "  return 0;\n}\n");
  const std::string flags = "cc -std=c99 -Wall -Wextra -Werror -pedantic -I" + dir;
  REQUIRE(run(flags + " -o " + dir + "/prog " + dir + "/main.c 2> " + dir + "/cc.log") == 0);
  REQUIRE(run(dir + "/prog > " + dir + "/out.txt") == 0);
  std::stringstream out(read_file(dir + "/out.txt"));
  Eigen::VectorXd y(6);
  for (int i = 0; i < 6; ++i) y(i) = 1e-7 * (i + 1);
  const Eigen::VectorXd want = st.K * y;
  for (int i = 0; i < 3; ++i) {
    double u = 0.0;
    out >> u;
    CHECK(std::abs(u - want(i)) <= 1e-14 * std::abs(want(i)));
  }
}

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "plant_models/errors.h"
#include "reports/figures.h"

namespace reports_test {
const ccs::SpecFile& spec_of(const std::string& which);
const ccs::DesignResult& result_of(const std::string& which);
std::string make_temp_dir();
std::string read_file(const std::string& path);
}  // namespace reports_test

using namespace ccs;
using namespace ccs::reports_detail;

namespace {

// PLplot's svg driver writes every character of a label as "&#xHH;".
std::string decode_entities(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.compare(i, 3, "&#x") == 0) {
      const std::size_t end = s.find(';', i);
      if (end != std::string::npos) {
        out += static_cast<char>(std::stoi(s.substr(i + 3, end - i - 3), nullptr, 16));
        i = end;
        continue;
      }
    }
    out += s[i];
  }
  return out;
}

}  // namespace

TEST_CASE("step_response of a first-order lag is 1 - exp(-t/tau) at the grid points") {
  const double tau = 2e-3;
  const StateSpace g{Eigen::MatrixXd::Constant(1, 1, -1.0 / tau),
                     Eigen::MatrixXd::Constant(1, 1, 1.0 / tau),
                     Eigen::MatrixXd::Constant(1, 1, 1.0), Eigen::MatrixXd::Zero(1, 1)};
  const Eigen::VectorXd t = step_time_grid({&g}, 101);
  CHECK(t(100) == Approx(8.0 * tau).epsilon(1e-14));
  const Eigen::MatrixXd y = step_response(g, 0, 3.0, t);
  for (Eigen::Index k = 0; k < t.size(); ++k)
    CHECK(std::abs(y(0, k) - 3.0 * (1.0 - std::exp(-t(k) / tau))) <= 1e-13);
}

TEST_CASE(
    "step_response of the paper-scaled error loop matches the closed form of the over-damped "
    "oscillator") {
  // eps_ddot + K_d eps_dot + K_p eps = d with K_p = 1e7, K_d = 5e4: poles -p1, -p2, and for a
  // unit step d the response is (1/K_p) (1 - (p2 e^{-p1 t} - p1 e^{-p2 t}) / (p2 - p1)).
  const double kp = 1e7, kd = 5e4;
  const double disc = std::sqrt(kd * kd - 4.0 * kp);
  const double p1 = 0.5 * (kd - disc), p2 = 0.5 * (kd + disc);
  Eigen::MatrixXd A(2, 2), B(2, 1), C(1, 2), D = Eigen::MatrixXd::Zero(1, 1);
  A << 0, 1, -kp, -kd;
  B << 0, 1;
  C << 1, 0;
  const StateSpace g{A, B, C, D};
  const Eigen::VectorXd t = step_time_grid({&g}, 401);
  CHECK(t(400) == Approx(8.0 / p1).epsilon(1e-9));
  const Eigen::MatrixXd y = step_response(g, 0, 1.0, t);
  for (Eigen::Index k = 0; k < t.size(); ++k) {
    const double exact =
        (1.0 / kp) * (1.0 - (p2 * std::exp(-p1 * t(k)) - p1 * std::exp(-p2 * t(k))) / (p2 - p1));
    CHECK(std::abs(y(0, k) - exact) <= 1e-9 / kp);
  }
}

TEST_CASE("step_response and step_time_grid reject bad arguments") {
  const StateSpace g{Eigen::MatrixXd::Constant(1, 1, -1.0), Eigen::MatrixXd::Constant(1, 1, 1.0),
                     Eigen::MatrixXd::Constant(1, 1, 1.0), Eigen::MatrixXd::Zero(1, 1)};
  const Eigen::VectorXd t = step_time_grid({&g}, 11);
  CHECK_THROWS_AS(step_response(g, 1, 1.0, t), InputError);
  Eigen::VectorXd uneven = t;
  uneven(5) += 0.01;
  CHECK_THROWS_AS(step_response(g, 0, 1.0, uneven), InputError);
  const StateSpace unstable{Eigen::MatrixXd::Constant(1, 1, 1.0), g.B, g.C, g.D};
  CHECK_THROWS_AS(step_time_grid({&unstable}, 11), InputError);
  CHECK_THROWS_AS(step_time_grid({&g}, 1), InputError);
}

TEST_CASE("the step figure uses the first spec whose outputs are positions") {
  CHECK(first_position_spec(reports_test::spec_of("mix")) == 0);      // contour_position (m)
  CHECK(first_position_spec(reports_test::spec_of("generic")) == 0);  // x1 (m)
  CHECK(first_position_spec(reports_test::spec_of("paper")) == 2);    // after effort (N) and robust
}

TEST_CASE("write_figures draws both figures as SVG with the controllers' names") {
  const std::string dir = reports_test::make_temp_dir();
  const auto files =
      write_figures(reports_test::spec_of("mix"), reports_test::result_of("mix"), dir);
  REQUIRE(files == std::vector<std::string>{"step_response.svg", "spec_values.svg"});
  for (const auto& f : files) {
    const std::string svg = decode_entities(reports_test::read_file(dir + "/" + f));
    CHECK(svg.find("<svg") != std::string::npos);
    CHECK(svg.find("Ka") != std::string::npos);
    CHECK(svg.find("Kb") != std::string::npos);
    CHECK(svg.find("K*") != std::string::npos);
    CHECK(svg.find("</svg>") != std::string::npos);
  }
  if (!std::getenv("CCS_KEEP")) std::filesystem::remove_all(dir);
}

TEST_CASE("a line chart is written as SVG with its series labels, and an empty panel is refused") {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "ccs_line_chart_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  ChartPanel p;
  p.title = "contour error";
  p.x_label = "t";
  p.x_unit = "s";
  p.y_label = "error";
  p.y_unit = "m";
  Series a{"true", {0.0, 0.5, 1.0}, {1e-8, 3e-8, 2e-8}, false};
  Series b{"estimated", {0.0, 0.5, 1.0}, {1.1e-8, 2.9e-8, std::nan("")}, true};
  p.series = {a, b};
  p.hlines = {4e-8};
  const std::string path = (dir / "chart.svg").string();
  write_line_chart(path, {p, p});
  std::ifstream in(path);
  const std::string svg = decode_entities(
      std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()));
  // the y axis is scaled to the data: 1e-8 m is labelled in nm
  CHECK_THAT(svg, Catch::Contains("<svg") && Catch::Contains("estimated") &&
                      Catch::Contains("error (nm)"));
  ChartPanel empty = p;
  empty.series = {Series{"none", {}, {}, false}};
  empty.hlines.clear();
  CHECK_THROWS_AS(write_line_chart((dir / "empty.svg").string(), {empty}), InputError);
  std::filesystem::remove_all(dir);
}

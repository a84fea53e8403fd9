#include <fmt/format.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <thread>

#include <unsupported/Eigen/MatrixFunctions>

#include "plant_models/errors.h"
#include "reports/figures.h"
#include "reports/report_util.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

#include <unistd.h>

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

TEST_CASE(
    "step_response of random MIMO systems of 1 to 8 states equals D u + C A^-1 (e^{At} - I) B u "
    "from the matrix exponential (the march's fixed-size and general paths alike)") {
  std::mt19937 g(42);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  int by_order[9] = {};
  for (int trial = 0; trial < 400 && *std::min_element(by_order + 1, by_order + 9) < 4; ++trial) {
    const int n = 1 + trial % 8, m = 1 + trial % 2, p = 1 + trial % 3;
    // A stable A with eigenvalues spread over two decades, coupled by a random similarity.
    Eigen::MatrixXd Q = Eigen::MatrixXd::NullaryExpr(n, n, [&] { return U(g); });
    Q += 2.0 * Eigen::MatrixXd::Identity(n, n);
    Eigen::VectorXd lam(n);
    for (int i = 0; i < n; ++i) lam(i) = -std::pow(10.0, 1.0 + 2.0 * (0.5 + 0.5 * U(g)));
    const Eigen::MatrixXd A = Q * lam.asDiagonal() * Q.inverse();
    const StateSpace sys{A, Eigen::MatrixXd::NullaryExpr(n, m, [&] { return U(g); }),
                         Eigen::MatrixXd::NullaryExpr(p, n, [&] { return U(g); }),
                         Eigen::MatrixXd::NullaryExpr(p, m, [&] { return U(g); })};
    if (!(max_real_pole(sys) < 0.0)) continue;
    ++by_order[n];
    const int in = trial % m;
    const double amp = 0.5 + U(g);
    const Eigen::VectorXd t = step_time_grid({&sys}, 1201);
    const Eigen::MatrixXd y = step_response(sys, in, amp, t);
    REQUIRE(y.rows() == p);
    REQUIRE(y.cols() == t.size());
    const Eigen::MatrixXd Ainv = A.inverse();
    const Eigen::VectorXd bu = amp * sys.B.col(in);
    double scale = 0.0, worst = 0.0;
    for (Eigen::Index k = 0; k < t.size(); k += 30) {
      const Eigen::MatrixXd E = (A * t(k)).exp();
      const Eigen::VectorXd ref =
          amp * sys.D.col(in) + sys.C * (Ainv * ((E - Eigen::MatrixXd::Identity(n, n)) * bu));
      scale = std::max(scale, ref.cwiseAbs().maxCoeff());
      worst = std::max(worst, (y.col(k) - ref).cwiseAbs().maxCoeff());
    }
    INFO("trial " << trial << ", " << n << " states");
    CHECK(worst <= 1e-10 * scale);
  }
  for (int n = 1; n <= 8; ++n) CHECK(by_order[n] >= 4);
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

TEST_CASE(
    "a FigureCapture keeps the figures in memory, byte-identical to the files, and writes none") {
  const std::string dir = reports_test::make_temp_dir();
  const auto& spec = reports_test::spec_of("mix");
  const auto& result = reports_test::result_of("mix");
  const auto files = write_figures(spec, result, dir);
  const std::string elsewhere = reports_test::make_temp_dir();
  std::vector<std::pair<std::string, std::string>> captured;
  {
    FigureCapture capture;
    warm_up_plplot();  // draws into a capture of its own, which it drops
    CHECK(capture.figures().empty());
    // A capture collects its own thread's figures only: another thread writes its files.
    const std::string other_thread = reports_test::make_temp_dir();
    std::thread([&] { CHECK(write_figures(spec, result, other_thread) == files); }).join();
    CHECK(capture.figures().empty());
    for (const auto& f : files)
      CHECK(reports_test::read_file(other_thread + "/" + f) ==
            reports_test::read_file(dir + "/" + f));
    if (!std::getenv("CCS_KEEP")) std::filesystem::remove_all(other_thread);
    {
      FigureCapture inner;  // the innermost capture collects
      const auto again = write_figures(spec, result, elsewhere);
      CHECK(again == files);
      CHECK(inner.figures().size() == files.size());
    }
    CHECK(capture.figures().empty());
    CHECK(write_figures(spec, result, elsewhere) == files);
    captured = capture.figures();
  }
  CHECK(std::filesystem::is_empty(elsewhere));
  REQUIRE(captured.size() == files.size());
  for (std::size_t i = 0; i < files.size(); ++i) {
    CHECK(captured[i].first == files[i]);
    CHECK(captured[i].second == reports_test::read_file(dir + "/" + files[i]));
  }
  if (!std::getenv("CCS_KEEP")) {
    std::filesystem::remove_all(dir);
    std::filesystem::remove_all(elsewhere);
  }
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

TEST_CASE("figure_name bounds a name and keeps only what an SVG text can hold") {
  CHECK(figure_name("K1") == "K1");
  CHECK(figure_name(std::string(60, 'a')) == std::string(60, 'a'));
  CHECK(figure_name(std::string(61, 'a')) == std::string(57, 'a') + "...");
  CHECK(figure_name(std::string(100000, 'b')).size() == 60);
  // Code points, not bytes: 70 x "ε" (2 bytes each) is cut after 57 of them, never inside one.
  std::string eps;
  for (int i = 0; i < 70; ++i) eps += "\xce\xb5";
  CHECK(figure_name(eps) == eps.substr(0, 2 * 57) + "...");
  CHECK(figure_name("a\tb\nc\rd") == "a b c d");
  CHECK(figure_name(std::string("nul\0\x01\x7f", 6)) == "nul???");
  CHECK(figure_name("bad \xff\xfe \xc0\xaf \xed\xa0\x80 end") == "bad ?? ?? ??? end");
  CHECK(figure_name("\xe6\xbc\xa2\xe5\xad\x97 \xf0\x9f\x99\x82") ==
        "\xe6\xbc\xa2\xe5\xad\x97 \xf0\x9f\x99\x82");  // CJK and an emoji are kept
  CHECK(figure_name("\xef\xbf\xbe") == "?");  // U+FFFE: a code point, but not an XML character
  CHECK(figure_name("") == "(unnamed)");
  CHECK(figure_name(" \n\t ") == "(unnamed)");
  CHECK(figure_name("K#1") == "K#1");  // PLplot's escape is doubled later, once
}

TEST_CASE(
    "figures of names of any length and any bytes are drawn (PLplot crashed on ~1030 "
    "characters), bounded and as typed") {
  SpecFile spec = reports_test::spec_of("mix");
  DesignResult r = reports_test::result_of("mix");
  const std::string long_name = "L" + std::string(5000, 'x');
  r.samples[0].name = long_name;
  r.samples[1].name = std::string("K#1 \x01\n\xff", 8);
  spec.specs[0].name = std::string(1100, 's');
  spec.specs[1].name = "";
  // A channel renamed in the plant and in the spec alike (the figure finds its unit by name).
  spec.plant.z_names[static_cast<std::size_t>(spec.specs[0].outputs[0])] =
      spec.specs[0].output_names[0] = std::string(2000, 'o');
  spec.specs[0].input_names[0] = "in\x1b[31m";
  const std::string dir = reports_test::make_temp_dir();
  std::vector<std::string> files;
  REQUIRE_NOTHROW(files = write_figures(spec, r, dir));
  REQUIRE(files == std::vector<std::string>{"step_response.svg", "spec_values.svg"});
  for (const auto& f : files) {
    INFO(f);
    const std::string raw = reports_test::read_file(dir + "/" + f);
    CHECK(raw.find("</svg>") != std::string::npos);
    // No control character is written, raw or as a character reference (invalid in XML 1.0).
    CHECK(std::none_of(raw.begin(), raw.end(), [](char c) {
      return static_cast<unsigned char>(c) < 0x20 && c != '\n' && c != '\t' && c != '\r';
    }));
    for (int c = 1; c < 0x20; ++c)
      if (c != '\n' && c != '\t' && c != '\r')
        CHECK(raw.find(fmt::format("&#x{:x};", c)) == std::string::npos);
    const std::string svg = decode_entities(raw);
    CHECK(svg.find("L" + std::string(56, 'x') + "...") != std::string::npos);
    CHECK(svg.find(std::string(61, 'x')) == std::string::npos);
    CHECK(svg.find("K#1") != std::string::npos);  // '#' drawn as typed, not a PLplot escape
  }
  const std::string spec_svg = decode_entities(reports_test::read_file(dir + "/spec_values.svg"));
  CHECK(spec_svg.find(std::string(57, 's') + "...") != std::string::npos);
  CHECK(spec_svg.find("(unnamed)") != std::string::npos);
  const std::string step_svg = decode_entities(reports_test::read_file(dir + "/step_response.svg"));
  CHECK(step_svg.find(std::string(57, 'o') + "...") != std::string::npos);
  if (!std::getenv("CCS_KEEP")) std::filesystem::remove_all(dir);
}

TEST_CASE("line chart titles, axis labels and series labels are bounded too") {
  const std::string dir = reports_test::make_temp_dir();
  ChartPanel p;
  p.title = std::string(3000, 't');
  p.x_label = std::string(3000, 'x');
  p.x_unit = "s";
  p.y_label = "y\x02";
  p.y_unit = std::string(2000, 'u');
  p.series = {Series{std::string(4000, 'n'), {0.0, 1.0}, {1.0, 2.0}, false},
              Series{"", {0.0, 1.0}, {2.0, 1.0}, true}};
  REQUIRE_NOTHROW(write_line_chart(dir + "/c.svg", {p}));
  const std::string svg = decode_entities(reports_test::read_file(dir + "/c.svg"));
  CHECK(svg.find("</svg>") != std::string::npos);
  CHECK(svg.find(std::string(57, 'n') + "...") != std::string::npos);
  CHECK(svg.find(std::string(kFigureTextMax + 1, 't')) == std::string::npos);
  CHECK(svg.find(std::string(kFigureTextMax - 3, 't')) != std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_CASE("the plotted polyline keeps every dropped point within its tolerance of the drawn line") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    // Step-like responses: decaying modes, a lightly damped oscillation, and now and then a
    // jump, on 801 points as the step figure draws them.
    const std::size_t n = 801;
    std::vector<double> x(n), y(n);
    const double a = 1.0 + 50.0 * u(rng), w = 200.0 * u(rng), zeta = 0.01 + 0.5 * u(rng);
    const double jump_at = u(rng) < 0.3 ? u(rng) : 2.0;
    for (std::size_t i = 0; i < n; ++i) {
      x[i] = static_cast<double>(i) / static_cast<double>(n - 1);
      y[i] = 1.0 - std::exp(-a * x[i]) + 0.3 * std::exp(-zeta * w * x[i]) * std::sin(w * x[i]) +
             (x[i] >= jump_at ? 0.5 : 0.0);
    }
    const double tol = 2e-4 * 2.0;
    const std::vector<std::size_t> keep = decimate_polyline(x, y, tol);
    INFO("trial " << trial);
    REQUIRE(keep.size() >= 2);
    CHECK(keep.front() == 0);
    CHECK(keep.back() == n - 1);
    CHECK(std::is_sorted(keep.begin(), keep.end()));
    CHECK(std::adjacent_find(keep.begin(), keep.end()) == keep.end());
    // Independently: the linear interpolation of the kept points at every original x.
    double worst = 0.0;
    for (std::size_t s = 0; s + 1 < keep.size(); ++s)
      for (std::size_t i = keep[s]; i <= keep[s + 1]; ++i) {
        const double f = (x[i] - x[keep[s]]) / (x[keep[s + 1]] - x[keep[s]]);
        worst = std::max(worst, std::abs(y[i] - (y[keep[s]] + f * (y[keep[s + 1]] - y[keep[s]]))));
      }
    CHECK(worst <= tol);
    // The same greedy choice as testing every chord point by point (the O(n) slope intervals
    // decide like the chord's own values, away from rounding-level ties).
    std::vector<std::size_t> greedy{0};
    for (std::size_t a = 0, b = 2; b < n; ++b) {
      bool ok = true;
      for (std::size_t i = a + 1; i < b && ok; ++i)
        ok = std::abs(y[i] - (y[a] + (y[b] - y[a]) * (x[i] - x[a]) / (x[b] - x[a]))) <= tol;
      if (!ok) greedy.push_back(a = b - 1);
    }
    greedy.push_back(n - 1);
    CHECK(keep == greedy);
  }
  // A repeated abscissa, and a NaN right after a kept point: every point that is not on a
  // drawn chord is kept (a NaN is never dropped as "within tol").
  {
    std::vector<double> x{0.0, 1.0, 1.0, 2.0, 3.0}, y{0.0, 1.0, 3.0, 2.0, 3.0};
    const auto keep = decimate_polyline(x, y, 0.1);
    CHECK(keep == std::vector<std::size_t>{0, 1, 2, 3, 4});
    std::vector<double> xn{0.0, 1.0, 2.0, 3.0, 4.0, 5.0}, yn{0.0, 1.0, 0.0, NAN, 0.0, 0.0};
    const auto kn = decimate_polyline(xn, yn, 0.1);
    CHECK(std::find(kn.begin(), kn.end(), std::size_t{3}) != kn.end());
  }
  // A straight line needs its two ends; a spike is kept.
  std::vector<double> x(101), y(101);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = static_cast<double>(i), y[i] = 2.0 * x[i];
  CHECK(decimate_polyline(x, y, 1e-9).size() == 2);
  y[50] += 1.0;
  const auto keep = decimate_polyline(x, y, 1e-3);
  CHECK(std::find(keep.begin(), keep.end(), std::size_t{50}) != keep.end());
  CHECK(decimate_polyline({}, {}, 1.0).empty());
  CHECK(decimate_polyline({1.0}, {2.0}, 1.0) == std::vector<std::size_t>{0});
}

namespace {

struct SvgText {
  std::string text;
  double x = 0.0, y = 0.0, size = 0.0;
  bool upright = true;  // no rotation
  std::string anchor;
};

// The <text> elements PLplot's svg driver writes: position from the transform matrix(a b c d
// x y), font-size, text-anchor, and the tspans' characters.
std::vector<SvgText> svg_texts(const std::string& svg) {
  std::vector<SvgText> out;
  std::size_t at = 0;
  while ((at = svg.find("<text", at)) != std::string::npos) {
    const std::size_t end = svg.find("</text>", at);
    REQUIRE(end != std::string::npos);
    const std::string el = svg.substr(at, end - at);
    at = end;
    SvgText t;
    const auto attr = [&](const std::string& name) {
      const std::size_t p = el.find(name + "=\"");
      if (p == std::string::npos) return std::string();
      const std::size_t q = el.find('"', p + name.size() + 2);
      return el.substr(p + name.size() + 2, q - p - name.size() - 2);
    };
    t.size = std::atof(attr("font-size").c_str());
    t.anchor = attr("text-anchor");
    const std::string m = attr("transform");
    double a = 1, b = 0, c = 0, d = 1;
    if (std::sscanf(m.c_str(), "matrix(%lf %lf %lf %lf %lf %lf)", &a, &b, &c, &d, &t.x, &t.y) != 6)
      continue;
    t.upright = std::abs(b) < 1e-6 && std::abs(a - 1.0) < 1e-6;
    for (std::size_t s = el.find("<tspan"); s != std::string::npos; s = el.find("<tspan", s + 1)) {
      const std::size_t open = el.find('>', s), close = el.find("</tspan>", s);
      if (open != std::string::npos && close != std::string::npos)
        t.text += decode_entities(el.substr(open + 1, close - open - 1));
    }
    out.push_back(t);
  }
  return out;
}

}  // namespace

TEST_CASE(
    "the spec-value figure renders to PNG, names every spec, marks every series, and no two of "
    "its labels overlap") {
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml";
  SpecFile spec = load_spec_file(path);
  spec.verification.reset();
  const DesignResult r = run_design(spec);
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("ccs_fig_render_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto files = write_figures(spec, r, dir.string());
  REQUIRE(std::find(files.begin(), files.end(), "spec_values.svg") != files.end());
  std::ifstream in(dir / "spec_values.svg");
  const std::string svg((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::vector<SvgText> texts = svg_texts(svg);
  REQUIRE(texts.size() > 10);
  std::string all;
  for (const auto& t : texts) all += t.text + "\n";
  // Every word of every spec name, each measure, and every series of the legend.
  for (const auto& m : spec.specs) {
    std::size_t from = 0;
    while (from <= m.name.size()) {
      const std::size_t to = std::min(m.name.find('_', from), m.name.size());
      CHECK_THAT(all, Catch::Contains(m.name.substr(from, to - from)));
      from = to + 1;
    }
    CHECK_THAT(all, Catch::Contains(fmt::format("({})", to_string(m.measure))));
  }
  for (const char* label : {"K1", "K5", "K* exact", "K* sampled", "threshold"})
    CHECK_THAT(all, Catch::Contains(label));
  // Markers are shapes, not letters (the issue: "x, +, s, d, v" read as text).
  CHECK(svg.find("&#x25cb;") != std::string::npos);  // U+25CB white circle
  // No two upright labels on one line overlap. The SVG states position, anchor and size but not
  // the width: a DejaVu Sans character is at most ~0.6 em wide on average, so 0.55 em per
  // character (a label "contour_position" beside "contour_velocity", 16 characters each 150 px
  // apart at 20 px, failed this before the names were wrapped).
  for (std::size_t i = 0; i < texts.size(); ++i)
    for (std::size_t j = i + 1; j < texts.size(); ++j) {
      const SvgText &a = texts[i], &b = texts[j];
      // Labels only: a marker is a one-glyph text placed on its data point, where points may
      // legitimately crowd.
      const auto label = [](const SvgText& t) {
        return t.upright && t.text.size() > 1 &&
               std::all_of(t.text.begin(), t.text.end(),
                           [](char ch) { return static_cast<unsigned char>(ch) < 0x80; });
      };
      if (!label(a) || !label(b)) continue;
      if (std::abs(a.y - b.y) > 0.5 * std::max(a.size, b.size)) continue;
      const auto extent = [](const SvgText& t) {
        const double w = 0.55 * t.size * static_cast<double>(t.text.size());
        const double left = t.anchor == "middle" ? t.x - 0.5 * w
                            : t.anchor == "end"  ? t.x - w
                                                 : t.x;
        return std::pair{left, left + w};
      };
      const auto [a0, a1] = extent(a);
      const auto [b0, b1] = extent(b);
      INFO("'" << a.text << "' and '" << b.text << "'");
      CHECK((a1 <= b0 || b1 <= a0));
    }
  // Rendered as a person would look at it: rsvg-convert (librsvg2-bin, scripts/install-deps.sh).
  const std::filesystem::path png = dir / "spec_values.png";
  const std::string cmd =
      fmt::format("rsvg-convert '{}' -o '{}'", (dir / "spec_values.svg").string(), png.string());
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::ifstream pin(png, std::ios::binary);
  std::string head(8, '\0');
  pin.read(head.data(), 8);
  CHECK(head == "\x89PNG\r\n\x1a\n");
  CHECK(std::filesystem::file_size(png) > 20000);
  std::filesystem::remove_all(dir);
}

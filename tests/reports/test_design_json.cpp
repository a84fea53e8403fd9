#include <catch2/catch.hpp>

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>

#include "plant_models/errors.h"
#include "reports/report_util.h"
#include "reports/reports.h"

namespace reports_test {
const ccs::SpecFile& spec_of(const std::string& which);
const ccs::DesignResult& result_of(const std::string& which);
}  // namespace reports_test

using namespace ccs;
using reports_test::result_of;
using reports_test::spec_of;
using json = nlohmann::json;

namespace {

// %.17g round-trips doubles exactly, so the parsed JSON must equal the result bit for bit.
void check_matrix(const json& rows, const Eigen::MatrixXd& M) {
  REQUIRE(rows.is_array());
  REQUIRE(rows.size() == static_cast<std::size_t>(M.rows()));
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    REQUIRE(rows[static_cast<std::size_t>(i)].size() == static_cast<std::size_t>(M.cols()));
    for (Eigen::Index k = 0; k < M.cols(); ++k)
      CHECK(rows[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)].get<double>() ==
            M(i, k));
  }
}

}  // namespace

TEST_CASE("design_json holds the documented keys with the pipeline's values, exactly") {
  const SpecFile& spec = spec_of("mix");
  const DesignResult& r = result_of("mix");
  const json j = json::parse(design_json(spec, r, "9.9.9-test"));

  for (const char* key : {"spec_file", "plant", "specs", "samples", "lp", "combined", "meets_all",
                          "verdict", "tool_version", "notes"})
    CHECK(j.contains(key));
  CHECK(j["spec_file"] == "mix.toml");
  CHECK(j["tool_version"] == "9.9.9-test");
  CHECK(j["spec_sha256"] == reports_detail::sha256_hex(spec.text));

  CHECK(j["plant"]["kind"] == "frenet_error");
  CHECK(j["plant"]["states"] == 6);
  CHECK(j["plant"]["w"] == json({"d_t", "d_n", "d_b"}));
  CHECK(j["plant"]["u"] == json({"u_t", "u_n", "u_b"}));
  CHECK(j["plant"]["y"].size() == 6);
  CHECK(j["plant"]["z"].size() == 12);

  REQUIRE(j["specs"].size() == 3);
  CHECK(j["specs"][0]["name"] == "contour_position");
  CHECK(j["specs"][0]["measure"] == "hinf");
  CHECK(j["specs"][0]["max"].get<double>() == 1e-7);
  CHECK(j["specs"][0]["unit"] == "m");
  CHECK(j["specs"][0]["inputs"] == json({"d_n", "d_b"}));
  CHECK(j["specs"][0]["outputs"] == json({"eps_n", "eps_b"}));
  CHECK(j["specs"][2]["measure"] == "step_peak");

  REQUIRE(j["samples"].size() == r.samples.size());
  for (std::size_t s = 0; s < r.samples.size(); ++s) {
    const json& js = j["samples"][s];
    CHECK(js["name"] == r.samples[s].name);
    CHECK(js["kind"] == "gain");
    check_matrix(js["K"], spec.controllers[s].gain);
    CHECK(js["stable"] == r.samples[s].loop.internally_stable);
    CHECK(js["closed_loop_max_real_pole"].get<double>() == r.samples[s].loop.max_real_pole);
    for (std::size_t k = 0; k < spec.specs.size(); ++k) {
      CHECK(js["values"][spec.specs[k].name].get<double>() == r.samples[s].values[k]);
      CHECK(js["meets"][spec.specs[k].name].get<bool>() == r.samples[s].meets[k]);
    }
  }
  // The case is built so that each sample fails one spec the other meets.
  CHECK_FALSE(j["samples"][0]["meets"]["lag_velocity"].get<bool>());
  CHECK_FALSE(j["samples"][1]["meets"]["contour_position"].get<bool>());

  const json& lp = j["lp"];
  CHECK(lp["objective"] == "max_margin");
  CHECK(lp["status"] == std::string(to_string(r.lp.status)));
  CHECK(lp["worst_normalized"].get<double>() == r.lp.worst_normalized);
  CHECK(lp["message"] == r.lp.message);
  CHECK(lp["lambda"]["Ka"].get<double>() == r.lp.lambda(0));
  CHECK(lp["lambda"]["Kb"].get<double>() == r.lp.lambda(1));
  REQUIRE(lp["binding_specs"].size() == r.lp.binding_specs.size());
  for (std::size_t b = 0; b < r.lp.binding_specs.size(); ++b)
    CHECK(lp["binding_specs"][b] ==
          spec.specs[static_cast<std::size_t>(r.lp.binding_specs[b])].name);

  const json& c = j["combined"];
  REQUIRE(c.is_object());
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    CHECK(c["bound"][spec.specs[k].name].get<double>() == r.combined.bound[k]);
    CHECK(c["exact"][spec.specs[k].name].get<double>() == r.combined.exact[k]);
    CHECK(c["meets"][spec.specs[k].name].get<bool>() == r.combined.meets[k]);
  }
  CHECK(c["meets_all"] == r.combined.meets_all);
  const json& k = c["controller"];
  CHECK(k["order"] == r.combined.K_star.n_states());
  CHECK(k["static"] == r.combined.is_static);
  check_matrix(k["A"], r.combined.K_star.A);
  check_matrix(k["B"], r.combined.K_star.B);
  check_matrix(k["C"], r.combined.K_star.C);
  check_matrix(k["D"], r.combined.K_star.D);
  REQUIRE(k["poles"].size() == static_cast<std::size_t>(r.combined.poles.size()));
  for (const auto& p : k["poles"]) CHECK(p.size() == 2);
  if (r.combined.dc_gain) check_matrix(k["dc_gain"], *r.combined.dc_gain);
  CHECK(c["order_before_reduction"] == r.combined.order_before_reduction);
  CHECK(c["closed_loop_max_real_pole"].get<double>() == r.combined.loop.max_real_pole);
  CHECK(c["combination_error"].get<double>() == r.combined.combination_error);
  CHECK(j["meets_all"] == r.meets_all);
  CHECK(j["verdict"] == r.verdict);
}

TEST_CASE("design_json is byte-identical for the same input, also across pipeline runs") {
  const SpecFile& spec = spec_of("mix");
  const std::string a = design_json(spec, result_of("mix"), "v");
  const std::string b = design_json(spec, result_of("mix"), "v");
  CHECK(a == b);
  const DesignResult again = run_design(spec);  // a fresh run of the whole pipeline
  CHECK(design_json(spec, again, "v") == a);
  CHECK(a.back() == '\n');
  CHECK(a.find("timestamp") == std::string::npos);
}

TEST_CASE("design_json prints doubles with %.17g and its keys in the documented order") {
  const std::string text = design_json(spec_of("mix"), result_of("mix"), "v");
  // 1e-7 is not a binary fraction: %.17g shows all 17 significant digits.
  CHECK(text.find("\"max\": 9.9999999999999995e-08") != std::string::npos);
  CHECK(text.find("\"servo_rate_hz\": 10000") != std::string::npos);
  const auto pos = [&](const char* key) { return text.find(std::string("\n  \"") + key + "\""); };
  CHECK(pos("spec_file") < pos("plant"));
  CHECK(pos("plant") < pos("specs"));
  CHECK(pos("specs") < pos("samples"));
  CHECK(pos("samples") < pos("lp"));
  CHECK(pos("lp") < pos("combined"));
  CHECK(pos("combined") < pos("meets_all"));
  CHECK(pos("meets_all") < pos("verdict"));
  CHECK(pos("verdict") < pos("tool_version"));
}

TEST_CASE(
    "design_json writes non-finite values as null and null lp/combined when nothing was combined") {
  const SpecFile& spec = spec_of("unstable");
  const DesignResult& r = result_of("unstable");
  REQUIRE_FALSE(r.samples[0].usable);
  const std::string text = design_json(spec, r, "v");
  // A strict JSON parser accepts it: no inf / nan tokens (messages may say "infinite").
  json j;
  REQUIRE_NOTHROW(j = json::parse(text));
  CHECK(j["samples"][0]["values"]["contour_position"].is_null());
  CHECK(j["samples"][0]["stable"] == false);
  CHECK(j["lp"].is_null());
  CHECK(j["combined"].is_null());
  CHECK(j["meets_all"] == false);
  CHECK(!j["verdict"].get<std::string>().empty());
}

TEST_CASE(
    "gains_json gives K* continuous and ZOH-discrete with channel names, units, sign convention") {
  const SpecFile& spec = spec_of("mix");
  const DesignResult& r = result_of("mix");
  const json j = json::parse(gains_json(spec, r));
  CHECK(j["sign_convention"].get<std::string>().find("u = K y") != std::string::npos);
  CHECK(j["order"] == r.combined.K_star.n_states());
  REQUIRE(j["inputs"].size() == 6);
  CHECK(j["inputs"][0]["name"] == "eps_t");
  CHECK(j["inputs"][0]["unit"] == "m");
  CHECK(j["inputs"][3]["name"] == "eps_dot_t");
  CHECK(j["inputs"][3]["unit"] == "m/s");
  REQUIRE(j["outputs"].size() == 3);
  CHECK(j["outputs"][1]["name"] == "u_n");
  CHECK(j["outputs"][1]["unit"] == "m/s^2");
  check_matrix(j["continuous"]["A"], r.combined.K_star.A);
  check_matrix(j["continuous"]["D"], r.combined.K_star.D);
  check_matrix(j["discrete"]["Ad"], r.combined.K_star_discrete.A);
  check_matrix(j["discrete"]["Bd"], r.combined.K_star_discrete.B);
  check_matrix(j["discrete"]["Cd"], r.combined.K_star_discrete.C);
  check_matrix(j["discrete"]["Dd"], r.combined.K_star_discrete.D);
  CHECK(j["discrete"]["sample_time"].get<double>() == 1.0 / 10000.0);
  CHECK(j["discrete"]["method"] == "zoh");
}

TEST_CASE("gains_json and gains_header refuse a result without K*, naming why") {
  CHECK_THROWS_AS(gains_json(spec_of("unstable"), result_of("unstable")), InputError);
  CHECK_THROWS_WITH(gains_header(spec_of("unstable"), result_of("unstable")),
                    Catch::Contains("no combined controller"));
}

TEST_CASE("sha256_hex matches the FIPS 180-4 test vectors") {
  using reports_detail::sha256_hex;
  CHECK(sha256_hex("") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  CHECK(sha256_hex("abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  CHECK(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq") ==
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  CHECK(sha256_hex(std::string(1000000, 'a')) ==
        "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST_CASE("design.json names every verification status, also a verification that did not run") {
  // A design without K* is not simulated: its status must be named, not printed as "?".
  VerificationReport v;
  v.status = VerificationStatus::kNotSimulated;
  v.message = "not simulated: the design has no combined controller K*";
  const json j = json::parse(design_json(spec_of("unstable"), result_of("unstable"), "test", &v));
  CHECK(j["verification"]["status"] == "not_simulated");
  CHECK_FALSE(j["verification"].contains("max_contour_error_true"));
  for (const VerificationStatus s :
       {VerificationStatus::kPassed, VerificationStatus::kFailedLimits,
        VerificationStatus::kRefusedSingular, VerificationStatus::kSimulationFailed,
        VerificationStatus::kNotSimulated})
    CHECK(std::string(reports_detail::verification_status_name(s)).find('?') == std::string::npos);
}

TEST_CASE("design.json of a spec path that is not UTF-8 is still written, with U+FFFD") {
  // A path from the command line can hold any bytes; JSON text cannot.
  SpecFile spec = spec_of("mix");
  spec.path = "dir\xff\xfe/mix.toml";
  std::string text;
  REQUIRE_NOTHROW(text = design_json(spec, result_of("mix"), "test"));
  const json j = json::parse(text);
  CHECK(j["spec_file"] == "dir\xef\xbf\xbd\xef\xbf\xbd/mix.toml");
}

TEST_CASE("poles are written without the eigensolver's rounding noise in the imaginary part") {
  using reports_detail::sorted_poles;
  Eigen::VectorXcd p(4);
  p << std::complex<double>(-187.938, -1.45506e-12), std::complex<double>(-1.0, 2.0),
      std::complex<double>(-1.0, -2.0), std::complex<double>(-5e-10, 1414.21);
  const auto v = sorted_poles(p);
  REQUIRE(v.size() == 4);
  CHECK(v[0] == std::pair<double, double>(-187.938, 0.0));  // noise dropped
  CHECK(v[1] == std::pair<double, double>(-1.0, -2.0));     // a real pair kept
  CHECK(v[2] == std::pair<double, double>(-1.0, 2.0));
  CHECK(v[3] == std::pair<double, double>(-5e-10, 1414.21));  // a marginal mode kept exactly
}

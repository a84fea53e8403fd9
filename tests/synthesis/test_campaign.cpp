// The Monte-Carlo campaign (issue 11, items 1-2): its statistics against closed forms and
// tabulated values, the draws' distributions, reproducibility of a draw from (seed, index)
// whatever runs it (threads, an MPI-like split), and outcomes that follow from the limits and
// the physics.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "plant_models/errors.h"
#include "specs/spec_file.h"
#include "synthesis/campaign.h"
#include "synthesis/detail/verify_options.h"
#include "synthesis/verify.h"
#include "tests/common/example_text.h"

using namespace ccs;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string spec_with_campaign(const std::string& campaign, const std::string& limits = "") {
  std::string text = ccs_test::example_text("mmt_3pprs.toml");
  if (!limits.empty()) {
    const auto pos = text.find("max_contour_error_m = 1e-6");
    REQUIRE(pos != std::string::npos);
    text.replace(pos, std::string("max_contour_error_m = 1e-6").size(), limits);
  }
  return text + "\n[campaign]\n" + campaign + "\n";
}

// Table V controller 1 (diagonal PD, K_d T = 0.18 at 50 kHz): a stable static law to simulate.
DiscreteController test_law() {
  return DiscreteController::static_gain(table_v_controllers()[0].second);
}

std::vector<std::int64_t> range(std::int64_t n) {
  std::vector<std::int64_t> v;
  for (std::int64_t i = 0; i < n; ++i) v.push_back(i);
  return v;
}

}  // namespace

TEST_CASE("campaign: the Clopper-Pearson interval matches its closed forms and tabulated values",
          "[synthesis][campaign]") {
  // k = 0 and k = n: the one-sided closed forms (alpha / 2)^(1/n).
  for (int n : {1, 5, 20, 200}) {
    const Interval none = clopper_pearson(0, n, 0.95);
    CHECK(none.lower == 0.0);
    CHECK(none.upper == Approx(1.0 - std::pow(0.025, 1.0 / n)).epsilon(1e-10));
    const Interval all = clopper_pearson(n, n, 0.95);
    CHECK(all.upper == 1.0);
    CHECK(all.lower == Approx(std::pow(0.025, 1.0 / n)).epsilon(1e-10));
  }
  // Tabulated exact intervals (e.g. Collett, Modelling Binary Data, and R's binom.test):
  // 5 of 10 -> [0.18709, 0.81291]; 3 of 20 -> [0.03207, 0.37893].
  const Interval a = clopper_pearson(5, 10, 0.95);
  CHECK(a.lower == Approx(0.187086).margin(5e-6));
  CHECK(a.upper == Approx(0.812914).margin(5e-6));
  const Interval b = clopper_pearson(3, 20, 0.95);
  CHECK(b.lower == Approx(0.032071).margin(5e-6));
  CHECK(b.upper == Approx(0.378927).margin(5e-6));
  // The defining tail equations hold at the bounds: P(X >= 3 | lower) = P(X <= 3 | upper) =
  // 0.025, by an independent sum of binomial terms.
  const auto pmf = [](int n, int j, double p) {
    double c = 1.0;
    for (int i = 1; i <= j; ++i) c *= static_cast<double>(n - j + i) / i;
    return c * std::pow(p, j) * std::pow(1.0 - p, n - j);
  };
  double upper_tail = 0.0, lower_tail = 0.0;
  for (int j = 3; j <= 20; ++j) upper_tail += pmf(20, j, b.lower);
  for (int j = 0; j <= 3; ++j) lower_tail += pmf(20, j, b.upper);
  CHECK(upper_tail == Approx(0.025).epsilon(1e-9));
  CHECK(lower_tail == Approx(0.025).epsilon(1e-9));
  CHECK_THROWS_AS(clopper_pearson(3, 2, 0.95), std::invalid_argument);

  // High confidence and many draws (review, 2026-12-20: a lower bound from 1 - a2 lost a2 to
  // rounding): at the bounds the tails, summed independently in long double, are a2.
  for (const auto& [k, n, conf] : {std::tuple<int, int, double>{9990, 10000, 0.999999},
                                   {99900, 100000, 0.99},
                                   {50, 100000, 0.999}}) {
    const Interval ci = clopper_pearson(k, n, conf);
    const long double a2 = 0.5L * (1.0L - conf);
    const auto tail = [&](long double p, int from, int to) {
      long double sum = 0.0L;
      for (int j = from; j <= to; ++j)
        sum += std::exp(std::lgamma((long double)n + 1) - std::lgamma((long double)j + 1) -
                        std::lgamma((long double)(n - j) + 1) + j * std::log(p) +
                        (n - j) * std::log1p(-p));
      return sum;
    };
    INFO(k << " of " << n << " at " << conf << ": [" << ci.lower << ", " << ci.upper << "]");
    CHECK(static_cast<double>(tail(ci.lower, k, n) / a2) == Approx(1.0).epsilon(1e-6));
    CHECK(static_cast<double>(tail(ci.upper, 0, k) / a2) == Approx(1.0).epsilon(1e-6));
  }
}

TEST_CASE("campaign: Spearman's rho and the quantiles match hand-computed values",
          "[synthesis][campaign]") {
  CHECK(spearman({1, 2, 3, 4, 5}, {1, 8, 27, 64, 125}) == Approx(1.0));  // monotone, nonlinear
  CHECK(spearman({1, 2, 3, 4, 5}, {5, 4, 3, 2, 1}) == Approx(-1.0));
  // Ties take their average rank: ranks (1, 2.5, 2.5, 4) and (1, 3, 2, 4): 4.5 / sqrt(4.5 * 5).
  CHECK(spearman({1, 2, 2, 3}, {1, 3, 2, 4}) == Approx(4.5 / std::sqrt(22.5)).epsilon(1e-14));
  // +inf (a stopped run) ranks highest: ranks (1, 3, 2) against (1, 2, 3).
  CHECK(spearman({1, 2, 3}, {1, kInf, 2}) == Approx(0.5));
  CHECK(std::isnan(spearman({1, 1, 1}, {1, 2, 3})));
  // Type 7 quantiles (numpy.quantile's default): 2.5 and 3.7 of (1, 2, 3, 4).
  CHECK(quantile({4, 1, 3, 2}, 0.5) == Approx(2.5));
  CHECK(quantile({4, 1, 3, 2}, 0.9) == Approx(3.7));
  CHECK(quantile({4, 1, 3, 2}, 1.0) == 4.0);
  CHECK(quantile({1, 2, kInf}, 0.5) == 2.0);
  CHECK(quantile({1, 2, kInf}, 0.75) == kInf);
}

TEST_CASE("campaign: draws follow their stated distributions and depend on (seed, index) only",
          "[synthesis][campaign]") {
  const SpecFile spec =
      parse_spec(spec_with_campaign("seed = 11\nmass_spread = 0.1\ngeometry_spread = 1e-6\n"
                                    "spindle_rpm = [100000, 200000]\ndelay_probability = 0.25\n"),
                 "campaign.toml");
  const std::vector<CampaignParameter> params = campaign_parameters(spec);
  REQUIRE(params.size() == 22);
  const int n = 4000;
  std::vector<double> sum(params.size(), 0.0);
  int delays = 0;
  for (int i = 0; i < n; ++i) {
    const std::vector<double> x = campaign_draw_values(spec, i);
    for (std::size_t j = 0; j < params.size(); ++j) {
      const CampaignParameter& p = params[j];
      if (j < 6) {  // masses: nominal x [0.9, 1.1]
        REQUIRE(x[j] >= 0.9 * p.nominal);
        REQUIRE(x[j] <= 1.1 * p.nominal);
      } else if (j < 9) {  // inertia-only dimensions: not drawn here
        REQUIRE(x[j] == p.nominal);
      } else if (j < 13) {
        REQUIRE(std::abs(x[j] / p.nominal - 1.0) <= 1e-6 * (1.0 + 1e-9));
      } else if (p.name == "spindle_rpm") {
        REQUIRE(x[j] >= 100000.0);
        REQUIRE(x[j] < 200000.0);
      } else if (p.name == "delay_ticks") {
        REQUIRE((x[j] == 0.0 || x[j] == 1.0));
        delays += x[j] == 1.0;
      }
      sum[j] += x[j];
    }
  }
  // Means within 4 standard errors: a uniform factor on [1 - s, 1 + s] has std s / sqrt(3).
  for (std::size_t j = 0; j < 6; ++j)
    CHECK(std::abs(sum[j] / n / params[j].nominal - 1.0) < 4.0 * 0.1 / std::sqrt(3.0 * n));
  CHECK(std::abs(sum[13] / n - 150000.0) < 4.0 * 1e5 / std::sqrt(12.0 * n));
  CHECK(std::abs(delays / double(n) - 0.25) < 4.0 * std::sqrt(0.25 * 0.75 / n));

  // The same (seed, index) gives the same draw; another seed another; and making one more
  // quantity uncertain leaves the others' values as they were (also the encoder noise, which
  // draws after the sensor noise's seed: a spec without it draws as before it existed).
  const SpecFile more =
      parse_spec(spec_with_campaign("seed = 11\nmass_spread = 0.1\ngeometry_spread = 1e-6\n"
                                    "spindle_rpm = [100000, 200000]\ndelay_probability = 0.25\n"
                                    "payload_kg = [0, 0.02]\n"),
                 "campaign.toml");
  const SpecFile encoders =
      parse_spec(spec_with_campaign("seed = 11\nmass_spread = 0.1\ngeometry_spread = 1e-6\n"
                                    "spindle_rpm = [100000, 200000]\ndelay_probability = 0.25\n"
                                    "encoder_noise_m = [0, 2e-9]\nencoder_noise_rad = [0, 1e-8]\n"),
                 "campaign.toml");
  const SpecFile other =
      parse_spec(spec_with_campaign("seed = 12\nmass_spread = 0.1\n"), "campaign.toml");
  const auto index_of = [&](const char* name) {
    for (std::size_t j = 0; j < params.size(); ++j)
      if (params[j].name == name) return j;
    FAIL("no campaign parameter " << name);
    return params.size();
  };
  const std::size_t payload = index_of("payload_kg"), enc_m = index_of("encoder_noise_m"),
                    enc_rad = index_of("encoder_noise_rad");
  CHECK(enc_m == 20);  // appended, after payload_kg (19)
  CHECK(enc_rad == 21);
  for (int i : {0, 1, 17, 3999}) {
    const std::vector<double> a = campaign_draw_values(spec, i), b = campaign_draw_values(more, i);
    const std::vector<double> e = campaign_draw_values(encoders, i);
    CHECK(a == campaign_draw_values(spec, i));
    for (std::size_t j = 0; j < a.size(); ++j) {
      if (j != payload) CHECK(a[j] == b[j]);
      if (j != enc_m && j != enc_rad) CHECK(a[j] == e[j]);
    }
    CHECK(b[payload] != a[payload]);
    CHECK(e[enc_m] > 0.0);
    CHECK(e[enc_m] < 2e-9);
    CHECK(e[enc_rad] > 0.0);
    CHECK(e[enc_rad] < 1e-8);
    CHECK(e[enc_m] / 2e-9 != e[enc_rad] / 1e-8);  // two numbers of the stream, not one
    CHECK(campaign_draw_values(other, i)[0] != a[0]);
    CHECK(campaign_sensor_seed(encoders, i) == campaign_sensor_seed(spec, i));
  }
  // The sensor noise's seeds as they were before the encoder noise existed (ddf7182's
  // draw_generator and discard(20), compiled on their own): a moved seed would change every
  // old campaign's noise.
  const std::vector<std::pair<int, unsigned>> recorded = {
      {0, 2188352942u}, {1, 768597808u}, {17, 1740967368u}, {3999, 3666291130u}};
  for (const auto& [i, seed] : recorded) CHECK(campaign_sensor_seed(spec, i) == seed);
  // The encoder noise's two numbers are not the seed's: with ranges [0, 1] a value is its
  // number's top 53 bits / 2^53, whose top 32 bits would be the seed.
  const SpecFile unit =
      parse_spec(spec_with_campaign("seed = 11\nmass_spread = 0.1\nencoder_noise_m = [0, 1]\n"
                                    "encoder_noise_rad = [0, 1]\n"),
                 "campaign.toml");
  for (int i : {0, 1, 17, 3999}) {
    const std::vector<double> u = campaign_draw_values(unit, i);
    const unsigned seed = campaign_sensor_seed(unit, i);
    for (std::size_t j : {enc_m, enc_rad}) {
      const auto bits = static_cast<std::uint64_t>(std::ldexp(u[j], 53));
      CHECK(static_cast<unsigned>(bits >> 21) != seed);
    }
  }
}

TEST_CASE("campaign: results are identical on one thread, two threads and split as two ranks",
          "[synthesis][campaign]") {
  const SpecFile spec =
      parse_spec(spec_with_campaign("seed = 5\nduration_s = 0.02\nmass_spread = 0.05\n"
                                    "spindle_rpm = [150000, 250000]\npayload_kg = [0, 0.01]\n"),
                 "campaign.toml");
  const DiscreteController k = test_law();
  const std::vector<CampaignDraw> one = run_campaign_draws(spec, k, range(6), 1);
  const std::vector<CampaignDraw> two = run_campaign_draws(spec, k, range(6), 2);
  // An MPI-like split: even and odd indices on their own, then merged by the summary.
  std::vector<CampaignDraw> split = run_campaign_draws(spec, k, {1, 3, 5}, 2);
  const std::vector<CampaignDraw> even = run_campaign_draws(spec, k, {0, 2, 4}, 1);
  split.insert(split.end(), even.begin(), even.end());
  CHECK(pack(one) == pack(two));
  const CampaignResult a = summarize_campaign(spec, one), b = summarize_campaign(spec, split);
  CHECK(pack(a.draws) == pack(b.draws));
  CHECK(a.message == b.message);
  CHECK(a.quantiles.contour == b.quantiles.contour);
  // A draw re-run alone is the batch's draw (the batch's draws read the path's ticks from one
  // table, the draw alone reads the path itself).
  CHECK(pack({run_campaign_draw(spec, k, 3)}) == pack({one[3]}));
  // The table the batch reads (run_campaign_draws: the draws' duration at the servo rate) covers
  // a draw's ticks on an identical() path, so that the draws read it rather than the path.
  const ReferencePath path = spec.verification->make_path();
  const auto n_ticks = static_cast<std::size_t>(std::llround(0.02 * spec.servo_rate_hz));
  const auto batch_table = verify_detail::reference_ticks(path, spec.servo_rate_hz, 0.02);
  REQUIRE(batch_table);
  CHECK(batch_table->ticks.size() == n_ticks);
  CHECK(batch_table->servo_rate_hz == spec.servo_rate_hz);
  CHECK(batch_table->path.identical(path));
  // The table is what a draw reads when it has one: a doctored tick moves the draw.
  ReferenceTicks doctored = tabulate_reference(path, spec.servo_rate_hz, n_ticks);
  CHECK(pack({run_campaign_draw(spec, {k}, 3, std::make_shared<const ReferenceTicks>(doctored))}) ==
        pack({one[3]}));
  doctored.ticks[n_ticks / 2].sample.p.x() += 1e-6;
  const CampaignDraw moved =
      run_campaign_draw(spec, {k}, 3, std::make_shared<const ReferenceTicks>(doctored));
  CHECK(moved.max_lag_error_true != one[3].max_lag_error_true);
  // pack / unpack round trip.
  CHECK(pack(unpack(pack(one), one[0].values.size())) == pack(one));
  CHECK_THROWS_AS(unpack(std::vector<double>(7), one[0].values.size()), std::invalid_argument);
  // Every run completed and has a finite, positive error.
  for (const CampaignDraw& d : one) {
    CHECK(d.outcome != CampaignOutcome::kDiverged);
    CHECK(d.max_contour_error_true > 0.0);
    CHECK(d.duration_s == Approx(0.02).margin(2e-5));
  }
}

TEST_CASE(
    "campaign: the verdict follows the limits, and the sensitivity finds the quantity that "
    "drives the error",
    "[synthesis][campaign]") {
  // Only the tool-tip payload varies (0..50 g, nothing else drawn, no sensor noise): a heavier
  // tool makes a larger mass mismatch, so the error rises with it and the rank correlation
  // must say so.
  const std::string c =
      "seed = 3\ndraws = 8\nduration_s = 0.05\nmass_spread = 0.0\n"
      "payload_kg = [0.0, 0.05]\n";
  const SpecFile spec = parse_spec(spec_with_campaign(c), "campaign.toml");
  const DiscreteController k = test_law();
  const CampaignResult r = summarize_campaign(spec, run_campaign_draws(spec, k, range(8), 2));
  REQUIRE(r.sensitivity.size() == 1);
  CHECK(r.sensitivity[0].parameter == "payload_kg");
  INFO("rho = " << r.sensitivity[0].rho_contour);
  CHECK(r.sensitivity[0].rho_contour > 0.9);
  CHECK(r.worst.size() == 5);
  // The worst draw is the one with the largest error.
  double largest = 0.0;
  for (const CampaignDraw& d : r.draws) largest = std::max(largest, d.max_contour_error_true);
  CHECK(r.draws[static_cast<std::size_t>(r.worst[0])].max_contour_error_true == largest);
  CHECK(r.quantiles.contour.back() == largest);

  // A contour-error limit below every draw's error: every draw fails its limits, none passes,
  // and the interval is the closed form for 0 of 8.
  const SpecFile tight =
      parse_spec(spec_with_campaign(c, "max_contour_error_m = 1e-15"), "campaign.toml");
  const CampaignResult t = summarize_campaign(tight, run_campaign_draws(tight, k, range(8), 2));
  CHECK(t.passed == 0);
  for (const CampaignDraw& d : t.draws) CHECK(d.outcome == CampaignOutcome::kFailedLimits);
  CHECK(t.pass_rate.upper == Approx(1.0 - std::pow(0.025, 1.0 / 8)).epsilon(1e-10));
  // With the default limit (1 um) and this gentle payload every draw passes.
  CHECK(r.passed == 8);
  CHECK(r.meets_min_pass_rate);
}

TEST_CASE("campaign: a drawn machine outside the parameter ranges is an outcome, not an abort",
          "[synthesis][campaign]") {
  // A rotor of 1.2 mg with +-50 % on every mass: some draws fall below the 1e-6 kg bound.
  std::string text = spec_with_campaign("seed = 2\nduration_s = 0.01\nmass_spread = 0.5\n");
  text += "\n[machine]\nm_rotor = 1.2e-6\n";
  const SpecFile spec = parse_spec(text, "campaign.toml");
  const CampaignResult r =
      summarize_campaign(spec, run_campaign_draws(spec, test_law(), range(12), 2));
  int inadmissible = 0;
  for (const CampaignDraw& d : r.draws) {
    const bool below = d.values[5] < 1e-6;  // m_rotor
    CHECK((d.outcome == CampaignOutcome::kInadmissible) == below);
    inadmissible += below;
  }
  CHECK(inadmissible > 0);
  CHECK(r.stopped >= inadmissible);
  CHECK(r.passed <= 12 - inadmissible);
}

TEST_CASE(
    "campaign compare: the samples run on the same machines, and K1 (which K* equals on "
    "the paper's case) gives K*'s numbers",
    "[synthesis][campaign]") {
  const SpecFile spec =
      parse_spec(spec_with_campaign("seed = 9\ndraws = 4\nduration_s = 0.05\ncompare = true\n"
                                    "payload_kg = [0.0, 0.02]\n"),
                 "campaign.toml");
  const DesignResult design = run_design(spec);
  REQUIRE(design.combined.lambda.size() == 5);
  REQUIRE(design.combined.lambda(0) == Approx(1.0));  // the paper's case: K* = K1
  const std::vector<CampaignController> ctl = campaign_controllers(spec, design);
  REQUIRE(ctl.size() >= 2);
  CHECK(ctl[0].name == "K*");
  CHECK(ctl[1].name == design.samples[0].name);
  const CampaignResult r = run_campaign(spec, design);
  REQUIRE(r.compared.size() == ctl.size() - 1);
  for (const CampaignDraw& d : r.draws) {
    REQUIRE(d.compared.size() == 3 * r.compared.size());
    CHECK(static_cast<int>(d.compared[0]) == static_cast<int>(d.outcome));
    CHECK(d.compared[1] == Approx(d.max_contour_error_true).epsilon(1e-9));
    CHECK(d.compared[2] == Approx(d.max_lag_error_true).epsilon(1e-9));
  }
  CHECK(r.compared[0].passed == r.passed);
  // The packed form carries the compared controllers.
  CHECK(pack(unpack(pack(r.draws), r.parameters.size(), r.compared.size())) == pack(r.draws));
}

// The searches of [samples] generate and [structured] on randomized hard cases (fixed seeds):
// small state-space plants (2-4 states) that are lightly damped, open-loop unstable, badly
// scaled (states over ~4 decades) or MIMO, measured in full (LQR samples) or by fewer outputs
// with measurement noise (LQG samples), with H2 / H-infinity / step-peak thresholds set around
// the given sample's own values so that some cases are feasible and some are not. What every
// case must satisfy, whatever the search found:
//   1. every generated sample is usable and its reported values are what an independent
//      evaluation of its closed loop gives;
//   2. each generated sample lowered the LP bound it was generated for, and the generation's
//      LP bound never rose;
//   3. K*'s reported values are what an independent evaluation of (P, K*) gives, and its
//      verdict follows from them;
//   4. K* is never worse than the given samples' own answer;
//   5. the structured gain's reported values and verdict are what an independent evaluation of
//      (P, K) gives, and it has the static form's size;
//   6. the exact-lambda lower bound never exceeds its best value.
#include <catch2/catch.hpp>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/generalized_plant.h"
#include "plant_models/state_space.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/sample_generation.h"

using namespace ccs;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kValueTol = 1e-8;  // reported vs independently re-evaluated values

using Rng = std::mt19937;

double uniform(Rng& g, double lo, double hi) { return std::uniform_real_distribution<>(lo, hi)(g); }
double gauss(Rng& g) { return std::normal_distribution<>(0.0, 1.0)(g); }
int pick(Rng& g, int lo, int hi) { return std::uniform_int_distribution<>(lo, hi)(g); }
bool coin(Rng& g, double p) { return std::bernoulli_distribution(p)(g); }

Eigen::MatrixXd gaussian(Rng& g, Eigen::Index r, Eigen::Index c) {
  Eigen::MatrixXd m(r, c);
  for (Eigen::Index i = 0; i < r; ++i)
    for (Eigen::Index j = 0; j < c; ++j) m(i, j) = gauss(g);
  return m;
}

std::string num(double v) { return fmt::format("{:.17g}", v); }

std::string matrix(const Eigen::MatrixXd& m) {
  std::string s = "[";
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    s += i ? ", [" : "[";
    for (Eigen::Index j = 0; j < m.cols(); ++j) s += (j ? ", " : "") + num(m(i, j));
    s += "]";
  }
  return s + "]";
}

std::string vector_text(const Eigen::VectorXd& v) {
  std::string s = "[";
  for (Eigen::Index i = 0; i < v.size(); ++i) s += (i ? ", " : "") + num(v(i));
  return s + "]";
}

std::string names(const std::vector<std::string>& n) {
  std::string s = "[";
  for (std::size_t i = 0; i < n.size(); ++i) s += (i ? ", \"" : "\"") + n[i] + "\"";
  return s + "]";
}

// A random case: the plant, the given samples and the candidate specs (thresholds set later).
struct SpecDef {
  std::string name, measure;
  std::vector<std::string> inputs, outputs;
  double max = 1.0;
};

struct Case {
  std::string kind;  // what makes it hard, for the messages
  bool sampled = false;
  bool output_feedback = false;
  double servo_rate_hz = 1e6;
  Eigen::MatrixXd A, B_w, B_u, C_z, D_zu, C_y, D_yw;
  std::vector<std::string> w, u, z, y;
  std::vector<std::string> controllers;  // TOML inline tables after "name = ..."
  std::vector<SpecDef> specs;
};

// A (n x n) with the features asked for. Modes in 0.1..50 rad/s.
Eigen::MatrixXd random_a(Rng& g, int n, bool lightly_damped, bool unstable) {
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  if (lightly_damped) {
    // Modal form: lightly damped pairs (damping ratio 1e-3..0.05), a real pole for odd n, then a
    // random well-conditioned similarity so that the modes are coupled in the states.
    int i = 0;
    for (; i + 1 < n; i += 2) {
      const double wn = std::pow(10.0, uniform(g, 0.0, 1.7));
      const double zeta = std::pow(10.0, uniform(g, -3.0, std::log10(0.05)));
      A(i, i + 1) = 1.0;
      A(i + 1, i) = -wn * wn;
      A(i + 1, i + 1) = -2.0 * zeta * wn;
    }
    if (i < n) A(i, i) = -uniform(g, 0.1, 5.0);
    const Eigen::MatrixXd S =
        Eigen::MatrixXd::Identity(n, n) + 0.3 * gaussian(g, n, n) / std::sqrt(double(n));
    A = S * A * S.inverse();
  } else {
    A = 2.0 * gaussian(g, n, n);
  }
  // Shift the spectrum so that its right-most real part is where the case wants it.
  const double a = Eigen::EigenSolver<Eigen::MatrixXd>(A).eigenvalues().real().maxCoeff();
  if (unstable) {
    A += (uniform(g, 0.2, 3.0) - a) * Eigen::MatrixXd::Identity(n, n);
  } else if (!lightly_damped && a > -0.1) {
    A -= (a + uniform(g, 0.1, 1.0)) * Eigen::MatrixXd::Identity(n, n);
  }
  return A;
}

// kind: 0 lightly damped, 1 open-loop unstable, 2 badly scaled, 3 MIMO, 4 a mix of them.
Case random_case(Rng& g, int kind, bool output_feedback, bool sampled) {
  Case c;
  c.output_feedback = output_feedback;
  c.sampled = sampled;
  const int n = pick(g, 2, 4);
  const bool mix = kind == 4;
  const bool lightly = kind == 0 || (mix && coin(g, 0.5));
  const bool unstable = kind == 1 || (mix && coin(g, 0.5)) || (kind == 0 && coin(g, 0.3));
  const bool scaled = kind == 2 || (mix && coin(g, 0.5));
  const int n_u = (kind == 3 || (mix && coin(g, 0.5))) ? 2 : 1;
  const int n_d = pick(g, 1, 2);
  c.kind =
      fmt::format("n_x={} n_u={} n_d={}{}{}{}{}{}", n, n_u, n_d, lightly ? " lightly_damped" : "",
                  unstable ? " unstable" : "", scaled ? " badly_scaled" : "",
                  output_feedback ? " output_feedback" : "", sampled ? " sampled" : "");
  c.A = random_a(g, n, lightly, unstable);
  c.B_u = gaussian(g, n, n_u);
  Eigen::MatrixXd B_d = gaussian(g, n, n_d);
  const int n_zx = std::min(n, 2);
  Eigen::MatrixXd C_x = gaussian(g, n_zx, n);
  // Badly scaled: the states x' = S x with S over ~4 decades (the same system, a realization
  // whose LQR gains and Riccati solutions span as many decades).
  Eigen::VectorXd s = Eigen::VectorXd::Ones(n);
  if (scaled) {
    std::vector<double> e(n);
    for (int i = 0; i < n; ++i) e[i] = -2.0 + 4.0 * i / (n - 1) + uniform(g, -0.2, 0.2);
    std::shuffle(e.begin(), e.end(), g);
    for (int i = 0; i < n; ++i) s(i) = std::pow(10.0, e[i]);
    c.A = s.asDiagonal() * c.A * s.cwiseInverse().asDiagonal();
    c.B_u = s.asDiagonal() * c.B_u;
    B_d = s.asDiagonal() * B_d;
    C_x = C_x * s.cwiseInverse().asDiagonal();
  }
  const int n_y = output_feedback ? pick(g, 1, n - 1) : n;
  const int n_w = n_d + (output_feedback ? n_y : 0);
  c.B_w = Eigen::MatrixXd::Zero(n, n_w);
  c.B_w.leftCols(n_d) = B_d;
  for (int i = 0; i < n_d; ++i) c.w.push_back(fmt::format("d{}", i + 1));
  for (int i = 0; i < n_u; ++i) c.u.push_back(fmt::format("u{}", i + 1));
  for (int i = 0; i < n_zx; ++i) c.z.push_back(fmt::format("e{}", i + 1));
  for (int i = 0; i < n_u; ++i) c.z.push_back(fmt::format("f{}", i + 1));
  c.C_z = Eigen::MatrixXd::Zero(n_zx + n_u, n);
  c.C_z.topRows(n_zx) = C_x;
  c.D_zu = Eigen::MatrixXd::Zero(n_zx + n_u, n_u);
  c.D_zu.bottomRows(n_u) = Eigen::MatrixXd::Identity(n_u, n_u);
  if (output_feedback) {
    c.C_y = gaussian(g, n_y, n) * s.cwiseInverse().asDiagonal();
    c.D_yw = Eigen::MatrixXd::Zero(n_y, n_w);
    for (int i = 0; i < n_y; ++i) {
      // Measurement noise of 1e-3..1e-1 of the output's typical size.
      c.D_yw(i, n_d + i) =
          std::pow(10.0, uniform(g, -3.0, -1.0)) * c.C_y.row(i).norm() / std::sqrt(double(n));
      c.w.push_back(fmt::format("n{}", i + 1));
      c.y.push_back(fmt::format("m{}", i + 1));
    }
  } else {
    c.C_y = Eigen::MatrixXd::Identity(n, n);
    c.D_yw = Eigen::MatrixXd::Zero(n, n_w);
    for (int i = 0; i < n; ++i) c.y.push_back(fmt::format("x{}", i + 1));
  }
  // Given samples: LQR (full state) or LQG (output feedback) weights, Q in the unscaled
  // states' units (q / s^2), over 3 decades.
  const int n_given = output_feedback ? pick(g, 1, 2) : pick(g, 1, 2);
  Eigen::VectorXd r(n_u);
  for (int i = 0; i < n_u; ++i) r(i) = std::pow(10.0, uniform(g, -1.0, 1.0));
  for (int j = 0; j < n_given; ++j) {
    Eigen::VectorXd q(n);
    for (int i = 0; i < n; ++i) q(i) = std::pow(10.0, uniform(g, -1.0, 2.0)) / (s(i) * s(i));
    if (output_feedback) {
      Eigen::VectorXd v(n_y);
      for (int i = 0; i < n_y; ++i)
        v(i) = std::pow(10.0, uniform(g, -1.0, 1.0)) * std::pow(c.D_yw(i, n_d + i), 2);
      c.controllers.push_back(fmt::format("lqg = {{ q = {}, r = {}, v = {} }}", vector_text(q),
                                          vector_text(r), vector_text(v)));
    } else {
      c.controllers.push_back(
          fmt::format("lqr = {{ q = {}, r = {} }}", vector_text(q), vector_text(r)));
    }
  }
  // Candidate specs: the error e and the effort f, in H2 (on the disturbances: an LQG loop has
  // no feedthrough from the noise, a static output feedback would) and H-infinity (on every w).
  const std::vector<std::string> d(c.w.begin(), c.w.begin() + n_d);
  const std::vector<std::string> e(c.z.begin(), c.z.begin() + n_zx);
  const std::vector<std::string> f(c.z.begin() + n_zx, c.z.end());
  c.specs.push_back({"e_h2", "h2", d, e});
  c.specs.push_back({"f_h2", "h2", d, f});
  c.specs.push_back({"e_hinf", "hinf", c.w, e});
  c.specs.push_back({"f_hinf", "hinf", c.w, f});
  c.specs.push_back({"e_step", "step_peak", {d[0]}, e});
  c.servo_rate_hz =
      sampled ? std::pow(10.0, uniform(g, 3.3, 4.0)) : std::pow(10.0, uniform(g, 5.0, 6.0));
  return c;
}

std::string spec_text(const Case& c, const std::vector<SpecDef>& specs, int evaluations) {
  std::ostringstream t;
  t << "[design]\nname = \"random\"\nservo_rate_hz = " << num(c.servo_rate_hz) << "\ndomain = \""
    << (c.sampled ? "sampled" : "continuous") << "\"\n\n";
  t << "[plant]\nkind = \"state_space\"\n";
  t << "A = " << matrix(c.A) << "\nB_w = " << matrix(c.B_w) << "\nB_u = " << matrix(c.B_u)
    << "\nC_z = " << matrix(c.C_z) << "\nD_zu = " << matrix(c.D_zu) << "\nC_y = " << matrix(c.C_y)
    << "\nD_yw = " << matrix(c.D_yw) << "\nw = " << names(c.w) << "\nu = " << names(c.u)
    << "\nz = " << names(c.z) << "\ny = " << names(c.y) << "\n\n";
  for (std::size_t j = 0; j < c.controllers.size(); ++j)
    t << "[[controllers]]\nname = \"given" << j + 1 << "\"\n" << c.controllers[j] << "\n\n";
  for (const auto& s : specs)
    t << "[[specs]]\nname = \"" << s.name << "\"\nmeasure = \"" << s.measure
      << "\"\ninputs = " << names(s.inputs) << "\noutputs = " << names(s.outputs)
      << "\nmax = " << num(s.max) << "\n\n";
  t << "[lp]\nexact_lambda = true\n\n";
  t << "[samples]\ngenerate = true\nbudget = 2\nevaluations = " << evaluations << "\n\n";
  t << "[structured]\nform = \"static\"\nevaluations = 100\n\n";
  t << "[outputs]\nfigures = false\n";
  return t.str();
}

bool same(double a, double b, double tol) {
  if (std::isnan(a) || std::isnan(b)) return std::isnan(a) && std::isnan(b);
  if (std::isinf(a) || std::isinf(b)) return a == b;
  return std::abs(a - b) <= tol * std::max(std::abs(a), std::abs(b));
}

bool meets(const MeasureSpec& m, double v) { return v <= m.max * (1.0 + kSpecTolerance); }

// Each spec on the continuous loop of K, NaN where it cannot be evaluated (not stable, not
// certified, not defined).
std::vector<double> continuous_values(const SpecFile& spec, const GeneralizedPlant& P,
                                      const StateSpace& K) {
  std::vector<double> v(spec.specs.size(), kNaN);
  const ClosedLoop cl = closed_loop(P, K);
  if (!cl.internally_stable) return v;
  for (std::size_t k = 0; k < v.size(); ++k) try {
      v[k] = evaluate_spec(spec.specs[k], cl.H).value;
    } catch (const std::runtime_error&) {
    }
  return v;
}

// The same on the sampled loop of the discrete controller Kd at the servo period.
std::vector<double> sampled_values(const SpecFile& spec, const GeneralizedPlant& P,
                                   const StateSpace& Kd, bool* stable = nullptr) {
  std::vector<double> v(spec.specs.size(), kNaN);
  SampledLoop sl;
  try {
    sl = sampled_closed_loop(P, Kd, 1.0 / spec.servo_rate_hz);
  } catch (const NumericalError&) {
    sl.stable = false;
  }
  if (stable) *stable = sl.stable;
  if (!sl.stable) return v;
  for (std::size_t k = 0; k < v.size(); ++k) try {
      v[k] = evaluate_spec_sampled(spec.specs[k], sl).value;
    } catch (const std::runtime_error&) {
    }
  return v;
}

std::string list(const std::vector<double>& v) {
  std::string s;
  for (double x : v) s += (s.empty() ? "" : ", ") + fmt::format("{:.10g}", x);
  return "[" + s + "]";
}

struct Tally {
  int tried = 0, ran = 0, skipped = 0;
  int met = 0, generated = 0, structured_met = 0;
  int generation_differs = 0;  // cases whose generation differs from the certified-values one
  std::vector<int> recovered;  // trials whose K* kept its recovered realization (the fallback)
  // ... of them, the designed K* because the staircase's realization failed the exact check,
  // and because it certified fewer specs
  std::vector<int> recovered_check, recovered_certify;
};

// One case: thresholds around the first given sample's own values, then run_design and every
// property. Returns false when the case is legitimately unsolvable (skipped).
bool run_case(unsigned seed, int trial, int kind, bool output_feedback, bool sampled,
              Tally& tally) {
  Rng g(seed + 7919u * static_cast<unsigned>(trial));
  Case c = random_case(g, kind, output_feedback, sampled);
  ++tally.tried;
  INFO("seed " << seed << ", trial " << trial << ": " << c.kind);
  // Pass 1: the given sample's own values on every candidate spec (max = 1 placeholders).
  std::vector<double> own;
  bool fast = false;
  try {
    const SpecFile probe = parse_spec(spec_text(c, c.specs, 60), "random.toml");
    const StateSpace K = sample_controller(probe, probe.plant, probe.controllers[0]);
    const ClosedLoop cl = closed_loop(probe.plant, K);
    if (!cl.internally_stable) {
      ++tally.skipped;
      return false;
    }
    // The step peak only where the loop settles fast and is not stiff: its march takes about
    // (fastest / slowest decay) steps, and a fast Kalman filter beside a slow mode makes that
    // millions (minutes per evaluation, and the searches evaluate it hundreds of times).
    const double rho = poles(cl.H).cwiseAbs().maxCoeff();
    fast = cl.max_real_pole < -0.5 && rho < 300.0 * -cl.max_real_pole;
    SpecFile some = probe;
    some.specs.pop_back();  // e_step
    if (fast) some.specs.push_back(probe.specs.back());
    own = sampled ? sampled_values(
                        some, probe.plant,
                        sample_controller_discrete(probe, probe.plant, probe.controllers[0], K))
                  : continuous_values(some, probe.plant, K);
  } catch (const InputError& e) {
    UNSCOPED_INFO("skipped: " << e.what());
    ++tally.skipped;
    return false;
  } catch (const NumericalError& e) {
    FAIL_CHECK("the given sample's evaluation threw NumericalError: " << e.what());
    return true;
  }
  // Pass 2: a random subset with at least one error spec and one effort spec (they conflict),
  // thresholds 0.7..1.3 times the given sample's values.
  std::vector<SpecDef> chosen;
  const bool step = fast && coin(g, 0.35);
  const int error_pick = pick(g, 0, step ? 2 : 1);  // e_h2, e_hinf or e_step
  const int effort_pick = pick(g, 0, 1);            // f_h2 or f_hinf
  for (std::size_t k = 0; k < own.size(); ++k) {
    const SpecDef& s = c.specs[k];
    const bool want = (k == 0 && error_pick == 0) || (k == 2 && error_pick == 1) ||
                      (k == 4 && error_pick == 2) || (k == 1 && effort_pick == 0) ||
                      (k == 3 && effort_pick == 1) || (k < 4 && coin(g, 0.3));
    if (!want) continue;
    if (!(std::isfinite(own[k]) && own[k] > 0.0)) continue;
    SpecDef d = s;
    d.max = own[k] * uniform(g, 0.7, 1.3);
    chosen.push_back(d);
  }
  // No step peak on output-feedback cases: the LQG searches move the Kalman filter over decades,
  // and a fast filter beside a slow mode makes one step-peak evaluation take minutes.
  if (output_feedback)
    chosen.erase(std::remove_if(chosen.begin(), chosen.end(),
                                [](const SpecDef& d) { return d.measure == "step_peak"; }),
                 chosen.end());
  if (chosen.size() < 2) {
    ++tally.skipped;
    return false;
  }
  // The sampled step peak marches period by period until the response settles: with a step
  // peak, a servo rate of at most 20 kHz keeps that to ~1e5 periods.
  if (std::any_of(chosen.begin(), chosen.end(),
                  [](const SpecDef& d) { return d.measure == "step_peak"; }))
    c.servo_rate_hz = std::min(c.servo_rate_hz, 2e4);
  const std::string text = spec_text(c, chosen, pick(g, 60, 100));
  SpecFile spec;
  DesignResult r;
  try {
    spec = parse_spec(text, "random.toml");
    r = run_design(spec);
  } catch (const InputError& e) {
    UNSCOPED_INFO("skipped: " << e.what());
    ++tally.skipped;
    return false;
  } catch (const NumericalError& e) {
    FAIL_CHECK("run_design threw NumericalError: " << e.what() << "\nspec:\n" << text);
    return true;
  }
  ++tally.ran;
  INFO("spec:\n" << text);
  INFO("verdict: " << r.verdict);
  std::string notes;
  for (const auto& n : r.notes) notes += "\n  - " + n;
  INFO("notes:" << notes);
  if (notes.find("kept in its recovered realization") != std::string::npos)
    tally.recovered.push_back(trial);
  // The designed K* (not a counterpart) in its recovered realization: flagged, and unreduced.
  if (notes.find("- K* is kept in its recovered realization") != std::string::npos) {
    (notes.find("on which the exact check failed") != std::string::npos ? tally.recovered_check
                                                                        : tally.recovered_certify)
        .push_back(trial);
    CHECK(r.combined.recovered_realization);
    const StateSpace& K = sampled ? r.combined.K_star_discrete : r.combined.K_star;
    CHECK(K.n_states() == r.combined.order_before_reduction);
  }
  const std::size_t n_specs = spec.specs.size();
  const GeneralizedPlant& P = r.plant;

  // 1. Generated samples: usable, values as an independent evaluation gives (both columns).
  REQUIRE(r.generation);
  const SampleGenerationResult& gen = *r.generation;
  std::size_t n_generated = 0;
  for (std::size_t j = 0; j < r.samples.size(); ++j) {
    const SampleResult& s = r.samples[j];
    if (!s.generated) continue;
    ++n_generated;
    INFO("generated sample " << s.name << " (" << j << ")");
    CHECK(s.usable);
    CHECK(s.sampled_stable);
    CHECK(s.loop.internally_stable);
    REQUIRE(s.values.size() == n_specs);
    const std::vector<double> cv = continuous_values(spec, P, s.K);
    const std::vector<double> sv = sampled_values(spec, P, s.K_discrete);
    const std::vector<double>& dv = sampled ? sv : cv;
    INFO("reported " << list(s.values) << ", re-evaluated " << list(dv));
    for (std::size_t k = 0; k < n_specs; ++k) {
      CHECK(same(s.values[k], dv[k], kValueTol));
      CHECK(same(s.continuous[k], cv[k], kValueTol));
      CHECK(same(s.sampled[k], sv[k], kValueTol));
      CHECK(s.meets[k] == meets(spec.specs[k], dv[k]));
    }
  }
  CHECK(n_generated == gen.samples.size());
  tally.generated += static_cast<int>(n_generated);

  // 2. Each generated sample lowered the LP bound; the bound never rose.
  for (std::size_t i = 0; i < gen.samples.size(); ++i) {
    const GeneratedSample& gs = gen.samples[i];
    INFO("generation " << i << ": LP " << gs.lp_before << " -> " << gs.lp_after);
    CHECK(gs.lp_after < gs.lp_before);
    if (i > 0) CHECK(gs.lp_before == gen.samples[i - 1].lp_after);
  }
  INFO("generation LP " << gen.lp_start << " -> " << gen.lp_end << " (" << gen.stop_reason << ")");
  CHECK(gen.lp_end <= gen.lp_start);
  if (!gen.samples.empty()) CHECK(gen.lp_end == gen.samples.back().lp_after);
  // 2b. The searches score by H-infinity estimates (HinfMode::kEstimate), which are the
  // certified numbers wherever the certificate holds at its first try: the generation is then
  // the one on certified values, sample for sample, from the same given samples. Where a
  // candidate's value cannot be certified, its estimate stands in the search where a certified
  // search scores +inf, and the search may walk another way (trial 56 of seed 20240611: LP
  // bound 1.29586 against 1.29611, both generations' samples certified): counted, and bounded
  // in run_batch.
  {
    const std::size_t n_given = r.samples.size() - gen.samples.size();
    Eigen::MatrixXd phi(static_cast<Eigen::Index>(n_specs), static_cast<Eigen::Index>(n_given));
    std::vector<bool> usable(n_given);
    for (std::size_t j = 0; j < n_given; ++j) {
      usable[j] = r.samples[j].usable;
      for (std::size_t k = 0; k < n_specs; ++k) {
        const double v = r.samples[j].values[k];
        phi(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) =
            std::isfinite(v) ? v : 0.0;
      }
    }
    const SampleGenerationResult cert =
        generate_samples(spec, P, phi, usable, {}, HinfMode::kCertified);
    bool same_generation = cert.samples.size() == gen.samples.size() && cert.lp_end == gen.lp_end;
    for (std::size_t i = 0; same_generation && i < gen.samples.size(); ++i)
      same_generation = cert.samples[i].controller.q == gen.samples[i].controller.q &&
                        cert.samples[i].priced == gen.samples[i].priced;
    if (!same_generation) {
      ++tally.generation_differs;
      UNSCOPED_INFO("seed " << seed << ", trial " << trial
                            << ": the generation by estimates ends at LP " << gen.lp_end
                            << ", the one on certified values at " << cert.lp_end);
    }
  }

  // 3. K*: its values on its own loops, and the verdict that follows from them.
  const CombinedResult& cmb = r.combined;
  bool k_sampled_stable = false;
  const std::vector<double> k_sampled =
      sampled_values(spec, P, cmb.K_star_discrete, &k_sampled_stable);
  CHECK(k_sampled_stable == cmb.sampled_stable);
  REQUIRE(cmb.exact.size() == n_specs);
  REQUIRE(cmb.sampled.size() == n_specs);
  std::vector<double> k_exact(n_specs, kNaN);
  if (cmb.has_continuous) {
    const ClosedLoop cl = closed_loop(P, cmb.K_star);
    CHECK(cl.internally_stable);
    k_exact = continuous_values(spec, P, cmb.K_star);
  }
  INFO("K*: reported " << list(cmb.exact) << " / sampled " << list(cmb.sampled) << ", re-evaluated "
                       << list(k_exact) << " / " << list(k_sampled));
  bool all_c = cmb.has_continuous, all_s = k_sampled_stable;
  for (std::size_t k = 0; k < n_specs; ++k) {
    CHECK(same(cmb.exact[k], k_exact[k], kValueTol));
    CHECK(same(cmb.sampled[k], k_sampled[k], kValueTol));
    const bool mc = meets(spec.specs[k], k_exact[k]), ms = meets(spec.specs[k], k_sampled[k]);
    CHECK(cmb.meets[k] == mc);
    CHECK(cmb.sampled_meets[k] == ms);
    all_c = all_c && mc;
    all_s = all_s && ms;
  }
  CHECK(cmb.meets_all == all_c);
  CHECK(cmb.sampled_meets_all == all_s);
  CHECK(r.meets_all == (sampled ? all_s : all_c && k_sampled_stable));
  if (r.meets_all) ++tally.met;

  // 4. K* is never worse than the given samples' answer (in the design's domain).
  const std::vector<double>& k_design = sampled ? k_sampled : k_exact;
  double k_worst = 0.0;
  for (std::size_t k = 0; k < n_specs; ++k)
    k_worst =
        std::max(k_worst, std::isfinite(k_design[k]) ? k_design[k] / spec.specs[k].max
                                                     : std::numeric_limits<double>::infinity());
  REQUIRE(r.given);
  INFO("K* worst normalized " << k_worst << ", given samples' answer " << r.given->worst_normalized
                              << (r.given->exact ? " (exact)" : " (LP bound)"));
  if (r.given->exact) CHECK(k_worst <= r.given->worst_normalized * (1.0 + 1e-6));

  // 6. The exact-lambda lower bounds (with the given samples and with all), and K* no worse than
  // the exact-lambda best.
  // (Not run is a reported outcome: "exact-lambda optimization not done", with the reason.)
  if (r.exact_lambda) {
    const ExactLambdaResult& ex = *r.exact_lambda;
    INFO("exact lambda: best " << ex.best << ", lower bound " << ex.lower_bound << ", start "
                               << ex.start << ", " << ex.iterations << " evaluations, "
                               << ex.message);
    CHECK(ex.lower_bound <= ex.best * (1.0 + 1e-9));
    CHECK(ex.best <= ex.start * (1.0 + 1e-9));
    // K* is the mix at its lambda, so what its loop attains cannot exceed the certified best.
    const std::vector<double>& attained = sampled ? cmb.sampled_lower : cmb.exact_lower;
    double k_attained = 0.0;
    for (std::size_t k = 0; k < n_specs; ++k)
      if (std::isfinite(attained[k]))
        k_attained = std::max(k_attained, attained[k] / spec.specs[k].max);
    INFO("K* attains " << k_attained);
    CHECK(k_attained <= ex.best * (1.0 + 1e-8));
  }
  if (r.given->exact_lambda) {
    const ExactLambdaResult& ex = *r.given->exact_lambda;
    INFO("given exact lambda: best " << ex.best << ", lower bound " << ex.lower_bound);
    CHECK(ex.lower_bound <= ex.best * (1.0 + 1e-9));
  }

  // 5. The structured gain: n_u x n_y, its values and verdict as an independent evaluation.
  REQUIRE(r.structured);
  const StructuredResult& st = *r.structured;
  INFO("structured: " << st.message);
  if (st.K.size() > 0) {
    CHECK(st.K.rows() == P.n_u());
    CHECK(st.K.cols() == P.n_y());
    const StateSpace Ks = StateSpace::gain(st.K);
    CHECK(closed_loop(P, Ks).internally_stable == st.stable);
    bool s_stable = false;
    const std::vector<double> sv = sampled_values(spec, P, Ks, &s_stable);
    CHECK(s_stable == st.sampled_stable);
    // NaN where a loop is not stable (or a value not certified), as the result says.
    const std::vector<double> cv = continuous_values(spec, P, Ks);
    INFO("structured K = " << st.K << "\nreported " << list(st.continuous) << " / "
                           << list(st.sampled) << ", re-evaluated " << list(cv) << " / "
                           << list(sv));
    REQUIRE(st.continuous.size() == n_specs);
    REQUIRE(st.sampled.size() == n_specs);
    // In the continuous domain the gain must also hold the sampled loop stable (as K*).
    bool all = s_stable && (sampled || st.stable);
    double worst = 0.0;
    const std::vector<double>& dv = sampled ? sv : cv;
    for (std::size_t k = 0; k < n_specs; ++k) {
      CHECK(same(st.continuous[k], cv[k], kValueTol));
      CHECK(same(st.sampled[k], sv[k], kValueTol));
      all = all && meets(spec.specs[k], dv[k]);
      worst = std::max(worst, std::isfinite(dv[k]) ? dv[k] / spec.specs[k].max
                                                   : std::numeric_limits<double>::infinity());
    }
    CHECK(st.meets_all == all);
    CHECK(same(st.worst_normalized, worst, kValueTol));
    if (st.meets_all) ++tally.structured_met;
  }
  return true;
}

// Fixed trials of the output-feedback batch (seed 31415926), which gate with the rest:
// (Trial 141, two H-infinity norms no certificate reached on K*'s staircase realization, poles
// -5.9e6 .. -0.98, so that the verdict said no design meets every spec: K* takes its recovered
// realization where that certifies more specs, synthesis/design.cpp; a test below.)
// (Trial 142, h2_norm's Gramians 0.7 % apart on K*'s loop where lambda = (0, 1) and the
// sample's own loop certifies, was fixed by taking K* = K_j itself at a vertex of the simplex:
// synthesis/design.cpp vertex_sample; the trial now gates.)
// (Trial 107, an exact-lambda H2 cut 7.9e-8 above the measure in the sampled domain, was fixed
// by balancing each loop before the Gram matrix: synthesis/exact_lambda.cpp h2_gram.)

Tally run_batch(unsigned seed, int n_trials, bool output_feedback, int sampled_every, int min_ran,
                const std::vector<int>& only = {}, const std::vector<int>& skip = {}) {
  Tally tally;
  const auto t0 = std::chrono::steady_clock::now();
  for (int trial = 0; trial < n_trials; ++trial) {
    const auto in = [&](const std::vector<int>& v) {
      return std::find(v.begin(), v.end(), trial) != v.end();
    };
    if ((!only.empty() && !in(only)) || in(skip)) continue;
    const bool sampled = sampled_every > 0 && trial % sampled_every == sampled_every - 1;
    run_case(seed, trial, trial % 5, output_feedback, sampled, tally);
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  WARN(fmt::format(
      "seed {}: {} cases, {} ran, {} skipped, {} met every spec, {} generated "
      "samples, {} structured gains met every spec, {} generations differ from "
      "the certified-values one, K* kept its recovered realization in trials "
      "[{}], {:.1f} s",
      seed, tally.tried, tally.ran, tally.skipped, tally.met, tally.generated, tally.structured_met,
      tally.generation_differs, fmt::join(tally.recovered, ", "), s));
  REQUIRE(tally.ran >= min_ran);
  // Estimates that were wrong in general would make most generations differ; an uncertifiable
  // candidate met on the way makes one differ now and then (1 of 120 and 0 of 145 cases).
  CHECK(tally.generation_differs * 50 <= tally.ran);
  return tally;
}

}  // namespace

TEST_CASE("random full-state plants: the searches report only what exact evaluation confirms",
          "[synthesis][search_random]") {
  // 120 cases, one in five designed in the sampled domain; every one must run.
  run_batch(20240611u, 120, false, 5, 120);
}

TEST_CASE(
    "random output-feedback plants: the LQG searches report only what exact evaluation "
    "confirms",
    "[synthesis][search_random]") {
  // 150 cases, one in four in the sampled domain; at least 90 % must run (skipped: a case whose
  // random spec subset keeps fewer than two specs, or whose LQG problem parse_spec or
  // run_design refuses as unsolvable).
  const Tally t = run_batch(31415926u, 150, true, 4, 135);
  // The fallback to K*'s recovered realization (synthesis/design.cpp form_continuous_kstar) is
  // met here both ways, and run_case checks those designs like every other: they run (no
  // NumericalError) and every value is what an independent evaluation of the exported K*
  // gives. Where the staircase's realization (SLICOT TB01PD) fails the exact check H(P, K*) =
  // sum lambda_j H_j (1.1e-9..5.9e-9 relative where the recovered one met it to 1.5e-11),
  // the design threw (exit 3) without it; where it certifies fewer specs (trial 141: three
  // H-infinity values with no certificate within 1e-3 on the 9-state staircase realization,
  // poles -5.9e6 .. -0.98), the verdict said no design meets every spec. Which trials take it
  // moves with the rounding of any numerical change (h2_norm's refinement moved 29 and 111 off
  // and 105 and 113 on); an empty list means this batch no longer exercises the fallback and
  // needs other cases, not a looser check.
  CHECK_FALSE(t.recovered_check.empty());
  CHECK_FALSE(t.recovered_certify.empty());
  WARN(
      fmt::format("the exact check failed on the staircase's realization in trials [{}]; it "
                  "certified fewer specs in [{}]",
                  fmt::join(t.recovered_check, ", "), fmt::join(t.recovered_certify, ", ")));
}

TEST_CASE(
    "random output-feedback trial 266 of the 300-case sequence: the exact-lambda lower bound "
    "stays below its best value",
    "[synthesis][search_random]") {
  // It came out 1.3e-9 relative above (0.9746498085 against 0.9746498072): an H2 cut from the
  // Gram matrix above h2_norm's value, which only has to agree with it to 1e-8. Fixed by
  // scaling the H2 cuts by that accuracy (synthesis/exact_lambda.cpp, kH2CutAccuracy).
  run_batch(31415926u, 300, true, 4, 1, {266});
}

TEST_CASE(
    "random output-feedback trial 271 of the 300-case sequence: where the staircase's "
    "realization of the discrete K* fails the exact check, the recovered realization passes it",
    "[synthesis][search_random][recovery]") {
  // Designed in the sampled domain (20 states): the minimal realization met H_d(P, K*) =
  // sum lambda_j H_dj only to 1.07e-9, above kCombinationTol (exit 3); the recovered one,
  // balanced exactly, meets it. Should a numerical change move this trial off the fallback,
  // the test needs another reproducer, not a looser check.
  const Tally t = run_batch(31415926u, 300, true, 4, 1, {271});
  CHECK(t.recovered_check == std::vector<int>{271});
}

TEST_CASE(
    "random output-feedback trials 141 and 166 designed in the sampled domain: K*'s continuous "
    "counterpart certifies its specs in the recovered realization",
    "[synthesis][search_random][recovery]") {
  // The sequence with every case in the sampled domain. On the staircase's realization of the
  // continuous counterpart neither e_hinf nor f_hinf had a certificate within 1e-3 (the report
  // showed "not certified" and said the continuous values would give another verdict); on the
  // recovered realization both certify and its exact check holds.
  const std::vector<int> trials = {141, 166};
  CHECK(run_batch(31415926u, 300, true, 1, 2, trials).recovered == trials);
}

#include "synthesis/campaign.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <limits>
#include <mutex>
#include <numeric>
#include <random>
#include <stdexcept>
#include <thread>

#include "plant_models/errors.h"
#include "plant_models/pkm_kinematics.h"
#include "support/heap_pages.h"
#include "synthesis/detail/verify_options.h"
#include "synthesis/verify.h"
#include "verification/simulation.h"

namespace ccs {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The machine parameters the campaign draws, by group (Machine field names).
constexpr const char* kMassNames[] = {"m_carriage", "m_rail",     "m_slider",
                                      "m_link",     "m_platform", "m_rotor"};
constexpr const char* kInertiaNames[] = {"r_link", "t_platform", "r_rotor"};
constexpr const char* kGeometryNames[] = {"r_pf", "l_tool", "l_link", "r_base"};
constexpr std::size_t kMachineCount = 13;  // the three groups above
// Positions of the non-machine quantities in the parameter list.
constexpr std::size_t kSpindle = 13, kDelay = 14, kQuantM = 15, kQuantRad = 16, kNoiseM = 17,
                      kNoiseRad = 18, kPayload = 19, kEncoderNoiseM = 20, kEncoderNoiseRad = 21,
                      kParameterCount = 22;
// A draw's stream: numbers 0-19 the quantities kMassNames[0] .. kPayload, number 20 the sensor
// noise's seed, then the quantities added later (the encoder noise, numbers 21 and 22). A
// quantity appended to the list takes numbers after the seed, so that a spec that does not use
// it draws every machine and every noise sequence as before it existed.
constexpr std::size_t kSeedNumber = 20;
static_assert(kSeedNumber == kEncoderNoiseM,
              "campaign_draw_values skips the seed's number before the first appended quantity");

double Machine::*member_of(const char* name) {
  for (const MachineParameter& p : machine_parameters())
    if (std::string_view(p.name) == name) return p.member;
  throw std::logic_error(fmt::format("campaign: no machine parameter {}", name));
}

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// Draw i's generator: a function of (seed, i) only.
std::mt19937_64 draw_generator(std::uint64_t seed, std::int64_t index) {
  const std::uint64_t a = splitmix64(seed), b = splitmix64(a ^ static_cast<std::uint64_t>(index));
  std::seed_seq seq{static_cast<std::uint32_t>(a), static_cast<std::uint32_t>(a >> 32),
                    static_cast<std::uint32_t>(b), static_cast<std::uint32_t>(b >> 32)};
  return std::mt19937_64(seq);
}

// A uniform number in [0, 1) from 53 bits: the same on every standard library (unlike
// std::uniform_real_distribution, whose algorithm is unspecified).
double uniform01(std::mt19937_64& g) { return static_cast<double>(g() >> 11) * 0x1.0p-53; }

const CampaignSpec& campaign_of(const SpecFile& spec) {
  if (!spec.campaign || !spec.verification)
    throw InputError("campaign: the spec has no [campaign] and [verification] tables");
  return *spec.campaign;
}

// A draw's simulated time on `path`, s: the campaign's duration_s, at most the path's.
// run_campaign_draws() reads the shared ticks over the same time.
double draw_duration(const CampaignSpec& c, const ReferencePath& path) {
  return c.duration_s > 0.0 ? std::min(c.duration_s, path.duration()) : path.duration();
}

}  // namespace

const char* to_string(CampaignOutcome o) {
  switch (o) {
    case CampaignOutcome::kPassed:
      return "passed";
    case CampaignOutcome::kFailedLimits:
      return "failed_limits";
    case CampaignOutcome::kUnstableLoop:
      return "unstable_loop";
    case CampaignOutcome::kDiverged:
      return "diverged";
    case CampaignOutcome::kControllerFailed:
      return "controller_failed";
    case CampaignOutcome::kInadmissible:
      return "inadmissible_machine";
  }
  return "?";
}

bool stopped(CampaignOutcome o) {
  return o == CampaignOutcome::kDiverged || o == CampaignOutcome::kControllerFailed ||
         o == CampaignOutcome::kInadmissible;
}

std::vector<CampaignParameter> campaign_parameters(const SpecFile& spec) {
  const CampaignSpec& c = campaign_of(spec);
  const VerificationSpec& v = *spec.verification;
  std::vector<CampaignParameter> out;
  auto factor_group = [&](const auto& names, double s, const char* what) {
    for (const char* n : names) {
      CampaignParameter p{
          n, "m", spec.machine.*member_of(n), s > 0.0,
          s > 0.0 ? fmt::format("uniform, nominal x [1 - {0}, 1 + {0}] ({1})", s, what) : "fixed"};
      if (n[0] == 'm' && n[1] == '_') p.unit = "kg";
      out.push_back(std::move(p));
    }
  };
  factor_group(kMassNames, c.mass_spread, "mass_spread");
  factor_group(kInertiaNames, c.inertia_spread, "inertia_spread");
  factor_group(kGeometryNames, c.geometry_spread, "geometry_spread");
  auto ranged = [&](const char* name, const char* unit, const CampaignRange& r, double fallback) {
    CampaignParameter p{name, unit, r.given ? r.lo : fallback, r.varies(), "fixed"};
    if (r.varies()) {
      p.nominal = 0.5 * (r.lo + r.hi);
      p.distribution = fmt::format("uniform [{:.6g}, {:.6g}]", r.lo, r.hi);
    }
    out.push_back(std::move(p));
  };
  ranged("spindle_rpm", "rpm", c.spindle_rpm, v.spindle_rpm);
  {
    const bool varies = c.delay_given && c.delay_probability > 0.0 && c.delay_probability < 1.0;
    CampaignParameter p{"delay_ticks", "",
                        c.delay_given ? (c.delay_probability >= 1.0 ? 1.0 : 0.0)
                                      : static_cast<double>(v.delay_ticks),
                        varies, "fixed"};
    if (varies) {
      p.nominal = c.delay_probability;
      p.distribution = fmt::format("Bernoulli, 1 with p = {:.6g}", c.delay_probability);
    }
    out.push_back(std::move(p));
  }
  ranged("quantization_m", "m", c.quantization_m, v.quantization_m);
  ranged("quantization_rad", "rad", c.quantization_rad, v.quantization_rad);
  ranged("noise_m", "m", c.noise_m, v.noise_m);
  ranged("noise_rad", "rad", c.noise_rad, v.noise_rad);
  ranged("payload_kg", "kg", c.payload_kg, v.plant.payload_kg);
  ranged("encoder_noise_m", "m", c.encoder_noise_m, v.encoder_noise_m);
  ranged("encoder_noise_rad", "rad", c.encoder_noise_rad, v.encoder_noise_rad);
  return out;
}

std::vector<double> campaign_draw_values(const SpecFile& spec, std::int64_t index) {
  const CampaignSpec& c = campaign_of(spec);
  const std::vector<CampaignParameter> params = campaign_parameters(spec);
  std::mt19937_64 g = draw_generator(c.seed, index);
  std::vector<double> out(params.size());
  for (std::size_t j = 0; j < params.size(); ++j) {
    if (j == kSeedNumber) g.discard(1);  // the sensor noise's seed (run_campaign_draw)
    // One number per quantity whether it varies or not, so that the other quantities of a draw
    // do not change when one more is made uncertain.
    const double u = uniform01(g);
    const CampaignParameter& p = params[j];
    double x = p.nominal;
    if (p.varies) {
      if (j < kMachineCount) {
        const double s = j < 6 ? c.mass_spread : j < 9 ? c.inertia_spread : c.geometry_spread;
        x = p.nominal * (1.0 + s * (2.0 * u - 1.0));
      } else if (j == kDelay) {
        x = u < c.delay_probability ? 1.0 : 0.0;
      } else {
        const CampaignRange& r = j == kSpindle         ? c.spindle_rpm
                                 : j == kQuantM        ? c.quantization_m
                                 : j == kQuantRad      ? c.quantization_rad
                                 : j == kNoiseM        ? c.noise_m
                                 : j == kNoiseRad      ? c.noise_rad
                                 : j == kPayload       ? c.payload_kg
                                 : j == kEncoderNoiseM ? c.encoder_noise_m
                                                       : c.encoder_noise_rad;
        x = r.lo + u * (r.hi - r.lo);
      }
    }
    out[j] = x;
  }
  return out;
}

unsigned campaign_sensor_seed(const SpecFile& spec, std::int64_t index) {
  std::mt19937_64 g = draw_generator(campaign_of(spec).seed, index);
  g.discard(kSeedNumber);
  return static_cast<unsigned>(g() >> 32);
}

CampaignDraw run_campaign_draw(const SpecFile& spec, const DiscreteController& linear,
                               std::int64_t index) {
  return run_campaign_draw(spec, std::vector<DiscreteController>{linear}, index);
}

CampaignDraw run_campaign_draw(const SpecFile& spec, const std::vector<DiscreteController>& laws,
                               std::int64_t index,
                               std::shared_ptr<const ReferenceTicks> reference) {
  if (laws.empty()) throw std::invalid_argument("run_campaign_draw: no controller");
  const CampaignSpec& c = campaign_of(spec);
  static_assert(kParameterCount == 22);
  CampaignDraw d;
  d.index = index;
  d.values = campaign_draw_values(spec, index);
  const std::vector<double>& x = d.values;
  // The compared controllers' (outcome, max true contour error, max true lag error); a machine
  // that is not admissible or cannot reach the start is the same outcome for every controller.
  const auto set_all_compared = [&](CampaignOutcome o) {
    d.compared.clear();
    for (std::size_t k = 1; k < laws.size(); ++k)
      d.compared.insert(d.compared.end(), {static_cast<double>(o), 0.0, 0.0});
  };

  PlantVariant pv;
  pv.name = fmt::format("campaign draw {}", index);
  pv.machine = spec.machine;
  std::size_t j = 0;
  for (const char* n : kMassNames) pv.machine.*member_of(n) = x[j++];
  for (const char* n : kInertiaNames) pv.machine.*member_of(n) = x[j++];
  for (const char* n : kGeometryNames) pv.machine.*member_of(n) = x[j++];
  try {
    pv.machine.validate(pv.name);
  } catch (const InputError&) {
    d.outcome = CampaignOutcome::kInadmissible;  // a result: the report counts and names it
    set_all_compared(d.outcome);
    return d;
  }
  pv.imperfections = verify_detail::imperfections_of(spec.verification->plant, +1);
  PlantImperfections& im = pv.imperfections;
  im.payload_kg = x[kPayload];
  if (c.geometry_spread > 0.0 || !im.joint_offset.isZero(0.0)) im.sensor_model = spec.machine;

  // The draw's verification settings: the spec's, with the drawn quantities.
  SpecFile s = spec;
  VerificationSpec& v = *s.verification;
  v.spindle_rpm = x[kSpindle];
  v.delay_ticks = x[kDelay] > 0.5 ? 1 : 0;
  v.quantization_m = x[kQuantM];
  v.quantization_rad = x[kQuantRad];
  v.noise_m = x[kNoiseM];
  v.noise_rad = x[kNoiseRad];
  v.encoder_noise_m = x[kEncoderNoiseM];
  v.encoder_noise_rad = x[kEncoderNoiseRad];
  v.seed = campaign_sensor_seed(spec, index);  // the sensor noise: from (seed, index) too
  const ReferencePath path = v.make_path();
  const double duration = draw_duration(c, path);

  // The drawn machine against its singularity margin along the path: counted, not dropped.
  const SingularityScan scan = scan_path_singularity(pv.machine, path, 1e-3, duration);
  d.near_singular = !scan.ok();
  d.sigma_min = scan.min_sigma;

  if (!check_pose(pv.machine, path.sample(0.0).pose()).ok()) {
    d.outcome = CampaignOutcome::kDiverged;  // the drawn machine cannot reach the start pose
    set_all_compared(d.outcome);
    return d;
  }
  SimulationOptions o = verify_detail::base_options(s, v, duration);
  o.imperfections = im;
  o.record_every = std::numeric_limits<int>::max();  // statistics only, no traces
  o.reference_ticks = std::move(reference);

  // One controller on this machine: its sampled loop along the path, its run, its outcome.
  struct LawRun {
    SimulationResult result;
    double spectral_radius = 0.0;
    CampaignOutcome outcome = CampaignOutcome::kPassed;
  };
  const auto run_law = [&](const DiscreteController& linear) {
    LawRun out;
    const ControlLawConfig cfg = verify_detail::law_config(v, linear, v.gyro_compensation);
    const LoopVerdict loop = sampled_loop_verdict(s, cfg, {pv});
    out.spectral_radius = loop.worst.spectral_radius;
    ControlLaw law(spec.machine, cfg);
    law.reset();
    out.result = simulate(pv.machine, law, path, o);
    const SimulationResult& r = out.result;
    if (r.status == SimulationStatus::diverged) {
      out.outcome = CampaignOutcome::kDiverged;
    } else if (r.status == SimulationStatus::controller_failed) {
      out.outcome = CampaignOutcome::kControllerFailed;
    } else if (!loop.worst.stable) {
      out.outcome = CampaignOutcome::kUnstableLoop;
    } else {
      const std::vector<LimitCheck> limits = verify_detail::limit_checks(v, {&r});
      const bool ok =
          std::all_of(limits.begin(), limits.end(), [](const LimitCheck& l) { return l.ok; });
      out.outcome = ok ? CampaignOutcome::kPassed : CampaignOutcome::kFailedLimits;
    }
    return out;
  };
  const LawRun main = run_law(laws.front());
  const SimulationResult& r = main.result;
  d.spectral_radius = main.spectral_radius;
  d.max_contour_error_true = r.max_contour_error_true;
  d.max_lag_error_true = r.max_lag_error_true;
  d.max_lag_error_estimated = r.max_lag_error;
  d.saturated_ticks = static_cast<double>(r.saturated_ticks);
  d.duration_s = r.duration_s;
  d.outcome = main.outcome;
  for (std::size_t k = 1; k < laws.size(); ++k) {
    const LawRun other = run_law(laws[k]);
    d.compared.insert(d.compared.end(),
                      {static_cast<double>(other.outcome), other.result.max_contour_error_true,
                       other.result.max_lag_error_true});
  }
  return d;
}

std::vector<CampaignDraw> run_campaign_draws(
    const SpecFile& spec, const DiscreteController& linear,
    const std::vector<std::int64_t>& indices, int threads,
    const std::function<void(std::size_t, std::size_t)>& progress) {
  return run_campaign_draws(spec, std::vector<DiscreteController>{linear}, indices, threads,
                            progress);
}

std::vector<CampaignDraw> run_campaign_draws(
    const SpecFile& spec, const std::vector<DiscreteController>& laws,
    const std::vector<std::int64_t>& indices, int threads,
    const std::function<void(std::size_t, std::size_t)>& progress) {
  const std::size_t n = indices.size();
  std::vector<CampaignDraw> out(n);
  std::vector<std::exception_ptr> errors(n);
  if (n == 0) return out;
  std::size_t workers = threads > 0 ? static_cast<std::size_t>(threads)
                                    : std::max(1u, std::thread::hardware_concurrency());
  workers = std::min(workers, n);
  // Every draw reads the same path at the same ticks (what a draw draws, the machine, its
  // spindle speed, delay, payload and sensors, does not enter the path): read once, where the
  // draws save more than the table costs. On huge pages it costs about what 1-3 draws save; on
  // 4 kB pages, whose first touch is slow on some hosts (BENCHMARKS.md), up to ~14.
  std::shared_ptr<const ReferenceTicks> reference;
  if (n >= 4) {
    const CampaignSpec& c = campaign_of(spec);  // first: it names a missing table
    const ReferencePath path = spec.verification->make_path();
    reference = verify_detail::reference_ticks(path, spec.servo_rate_hz, draw_duration(c, path));
  }
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  std::mutex m;
  std::condition_variable cv;
  std::size_t done = 0;
  auto work = [&] {
    for (std::size_t i = next++; i < n && !stop; i = next++) {
      try {
        out[i] = run_campaign_draw(spec, laws, indices[i], reference);
      } catch (...) {
        errors[i] = std::current_exception();
        stop = true;
      }
      {
        std::lock_guard<std::mutex> lock(m);
        ++done;
      }
      cv.notify_one();
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(workers);
  try {
    for (std::size_t t = 0; t < workers; ++t)
      pool.emplace_back([&work] {
        back_thread_heap_with_huge_page();
        work();
      });
  } catch (...) {
    // Fewer threads than asked (thread creation failed): the ones started, or this thread, do
    // the rest; the results do not depend on it.
  }
  if (pool.empty()) work();
  std::exception_ptr progress_error;
  try {
    std::unique_lock<std::mutex> lock(m);
    std::size_t reported = 0;
    while (reported < n) {
      cv.wait_for(lock, std::chrono::milliseconds(100), [&] { return done > reported || stop; });
      const std::size_t now = done;
      lock.unlock();
      if (progress)
        for (std::size_t k = reported + 1; k <= now; ++k) progress(k, n);
      reported = now;
      lock.lock();
      if (stop) break;
    }
  } catch (...) {
    progress_error = std::current_exception();
    stop = true;
  }
  for (std::thread& t : pool) t.join();
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
  if (progress_error) std::rethrow_exception(progress_error);
  return out;
}

namespace {
constexpr std::size_t kPackedFields = 10;
}

std::vector<double> pack(const std::vector<CampaignDraw>& draws) {
  std::vector<double> b;
  for (const CampaignDraw& d : draws) {
    b.insert(b.end(),
             {static_cast<double>(d.index), static_cast<double>(d.outcome),
              d.near_singular ? 1.0 : 0.0, d.sigma_min, d.spectral_radius, d.max_contour_error_true,
              d.max_lag_error_true, d.max_lag_error_estimated, d.saturated_ticks, d.duration_s});
    b.insert(b.end(), d.values.begin(), d.values.end());
    b.insert(b.end(), d.compared.begin(), d.compared.end());
  }
  return b;
}

std::vector<CampaignDraw> unpack(const std::vector<double>& b, std::size_t n_values,
                                 std::size_t n_compared) {
  const std::size_t stride = kPackedFields + n_values + 3 * n_compared;
  if (b.size() % stride != 0)
    throw std::invalid_argument(fmt::format(
        "campaign: a buffer of {} numbers is not a whole number of draws of {}", b.size(), stride));
  std::vector<CampaignDraw> out(b.size() / stride);
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double* p = b.data() + i * stride;
    CampaignDraw& d = out[i];
    d.index = static_cast<std::int64_t>(p[0]);
    const int o = static_cast<int>(p[1]);
    if (o < 0 || o >= kCampaignOutcomes)
      throw std::invalid_argument(fmt::format("campaign: outcome code {} is not known", o));
    d.outcome = static_cast<CampaignOutcome>(o);
    d.near_singular = p[2] != 0.0;
    d.sigma_min = p[3];
    d.spectral_radius = p[4];
    d.max_contour_error_true = p[5];
    d.max_lag_error_true = p[6];
    d.max_lag_error_estimated = p[7];
    d.saturated_ticks = p[8];
    d.duration_s = p[9];
    d.values.assign(p + kPackedFields, p + kPackedFields + n_values);
    d.compared.assign(p + kPackedFields + n_values, p + stride);
    for (std::size_t k = 0; k < n_compared; ++k) {
      const double oc = d.compared[3 * k];
      if (!(oc >= 0.0 && oc < kCampaignOutcomes))
        throw std::invalid_argument(fmt::format("campaign: outcome code {} is not known", oc));
    }
  }
  return out;
}

namespace {

// log of a sum of binomial terms C(n, j) p^j (1 - p)^(n - j), 0 < p < 1, over j = j0..j1 (step
// +1 or -1 from j0): the log of each term from the previous one's by the ratio of consecutive
// terms, accumulated by log-sum-exp, so that neither the terms nor the sum underflow; it stops
// once the terms past the mode have fallen 60 nats (e^-60 ~ 1e-26) below the sum.
double log_binomial_sum(std::int64_t n, std::int64_t j0, std::int64_t j1, double p) {
  const double dn = static_cast<double>(n), lp = std::log(p), lq = std::log1p(-p);
  const double d0 = static_cast<double>(j0);
  double lt = std::lgamma(dn + 1.0) - std::lgamma(d0 + 1.0) - std::lgamma(dn - d0 + 1.0) + d0 * lp +
              (dn - d0) * lq;
  double ls = lt;
  const std::int64_t step = j1 >= j0 ? 1 : -1;
  const double mode = (dn + 1.0) * p;
  for (std::int64_t j = j0; j != j1;) {
    const double dj = static_cast<double>(j);
    // term(j + 1) / term(j) = (n - j) / (j + 1) p / q;  term(j - 1) / term(j) = j / (n - j + 1) q /
    // p
    lt += step > 0 ? std::log((dn - dj) / (dj + 1.0)) + lp - lq
                   : std::log(dj / (dn - dj + 1.0)) + lq - lp;
    j += step;
    const double hi = std::max(ls, lt);
    ls = hi + std::log1p(std::exp(std::min(ls, lt) - hi));
    const bool past_mode = step > 0 ? static_cast<double>(j) > mode : static_cast<double>(j) < mode;
    if (past_mode && lt < ls - 60.0) break;
  }
  return ls;
}

// The p in (0, 1) where f(p), monotone, crosses `target` (f increasing if `increasing`), to
// 1e-13 in p.
template <class F>
double bisect(F f, double target, bool increasing) {
  double lo = 0.0, hi = 1.0;
  while (hi - lo > 1e-13) {
    const double mid = 0.5 * (lo + hi);
    ((f(mid) < target) == increasing ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

Interval clopper_pearson(std::int64_t k, std::int64_t n, double confidence) {
  if (n <= 0 || k < 0 || k > n)
    throw std::invalid_argument(fmt::format("clopper_pearson: k = {} of n = {}", k, n));
  if (!(confidence > 0.0 && confidence <= kMaxConfidence))
    throw std::invalid_argument(fmt::format("clopper_pearson: confidence {}", confidence));
  // Both bounds solve a tail equation in log form, each on the tail that is small there, so
  // that a2 = (1 - confidence) / 2 is never lost against 1.
  const double log_a2 = std::log(0.5 * (1.0 - confidence));
  Interval r;
  // lower: P(X >= k | p) = a2 (increasing in p)
  if (k > 0) r.lower = bisect([&](double p) { return log_binomial_sum(n, k, n, p); }, log_a2, true);
  // upper: P(X <= k | p) = a2 (decreasing in p)
  if (k < n)
    r.upper = bisect([&](double p) { return log_binomial_sum(n, k, 0, p); }, log_a2, false);
  return r;
}

namespace {

std::vector<double> ranks(const std::vector<double>& x) {
  const std::size_t n = x.size();
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  auto key = [&](std::size_t i) { return std::isnan(x[i]) ? kInf : x[i]; };
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return key(a) < key(b); });
  std::vector<double> r(n);
  for (std::size_t i = 0; i < n;) {
    std::size_t j = i;
    while (j + 1 < n && key(order[j + 1]) == key(order[i])) ++j;
    const double avg = 0.5 * static_cast<double>(i + j) + 1.0;
    for (std::size_t k = i; k <= j; ++k) r[order[k]] = avg;
    i = j + 1;
  }
  return r;
}

}  // namespace

double spearman(const std::vector<double>& x, const std::vector<double>& y) {
  if (x.size() != y.size())
    throw std::invalid_argument("spearman: the two series differ in length");
  const std::size_t n = x.size();
  if (n < 3) return std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> rx = ranks(x), ry = ranks(y);
  const double mean = 0.5 * static_cast<double>(n + 1);
  double sxy = 0.0, sxx = 0.0, syy = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    sxy += (rx[i] - mean) * (ry[i] - mean);
    sxx += (rx[i] - mean) * (rx[i] - mean);
    syy += (ry[i] - mean) * (ry[i] - mean);
  }
  if (sxx == 0.0 || syy == 0.0) return std::numeric_limits<double>::quiet_NaN();
  return sxy / std::sqrt(sxx * syy);
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) throw std::invalid_argument("quantile: no values");
  if (!(q >= 0.0 && q <= 1.0)) throw std::invalid_argument("quantile: q outside [0, 1]");
  for (double& x : v)
    if (std::isnan(x)) x = kInf;
  std::sort(v.begin(), v.end());
  const double h = static_cast<double>(v.size() - 1) * q;
  const std::size_t lo = static_cast<std::size_t>(std::floor(h));
  const double f = h - static_cast<double>(lo);
  if (lo + 1 >= v.size() || f == 0.0) return v[lo];
  if (std::isinf(v[lo + 1])) return kInf;
  return v[lo] + f * (v[lo + 1] - v[lo]);
}

namespace {

// Quantiles of max errors where a stopped run counts as +inf.
CampaignQuantiles quantiles_of(const std::vector<double>& contour, const std::vector<double>& lag) {
  CampaignQuantiles q;
  for (double p : q.q) {
    q.contour.push_back(quantile(contour, p));
    q.lag.push_back(quantile(lag, p));
  }
  return q;
}

}  // namespace

CampaignResult summarize_campaign(const SpecFile& spec, std::vector<CampaignDraw> draws,
                                  const std::vector<std::string>& compared_names) {
  CampaignResult r;
  r.settings = campaign_of(spec);
  r.settings.draws = static_cast<int>(draws.size());
  r.parameters = campaign_parameters(spec);
  std::sort(draws.begin(), draws.end(),
            [](const CampaignDraw& a, const CampaignDraw& b) { return a.index < b.index; });
  for (std::size_t i = 0; i < draws.size(); ++i)
    if (draws[i].index != static_cast<std::int64_t>(i) ||
        draws[i].values.size() != r.parameters.size() ||
        draws[i].compared.size() != 3 * compared_names.size())
      throw std::invalid_argument(
          fmt::format("summarize_campaign: draw {} is missing, repeated or malformed", i));
  if (draws.empty()) throw std::invalid_argument("summarize_campaign: no draws");
  r.draws = std::move(draws);
  const auto n = static_cast<std::int64_t>(r.draws.size());
  std::vector<double> contour, lag;
  for (const CampaignDraw& d : r.draws) {
    if (d.passed()) ++r.passed;
    if (d.near_singular) ++r.near_singular;
    const bool halted = stopped(d.outcome);
    if (halted) ++r.stopped;
    if (d.outcome == CampaignOutcome::kUnstableLoop) ++r.unstable;
    // A run that stopped has no max error over the path: it counts as larger than any (and a
    // non-finite error, which a completed run cannot have, the same).
    const auto value = [&](double e) { return halted || !std::isfinite(e) ? kInf : e; };
    contour.push_back(value(d.max_contour_error_true));
    lag.push_back(value(d.max_lag_error_true));
  }
  r.pass_rate = clopper_pearson(r.passed, n, r.settings.confidence);
  r.meets_min_pass_rate = r.pass_rate.lower >= r.settings.min_pass_rate;
  r.quantiles = quantiles_of(contour, lag);
  for (std::size_t k = 0; k < compared_names.size(); ++k) {
    CampaignCompared cc;
    cc.name = compared_names[k];
    std::vector<double> ck, lk;
    for (const CampaignDraw& d : r.draws) {
      const auto o = static_cast<CampaignOutcome>(static_cast<int>(d.compared[3 * k]));
      const bool halted = stopped(o);
      cc.passed += o == CampaignOutcome::kPassed;
      cc.stopped += halted;
      const auto value = [&](double e) { return halted || !std::isfinite(e) ? kInf : e; };
      ck.push_back(value(d.compared[3 * k + 1]));
      lk.push_back(value(d.compared[3 * k + 2]));
    }
    cc.pass_rate = clopper_pearson(cc.passed, n, r.settings.confidence);
    cc.quantiles = quantiles_of(ck, lk);
    r.compared.push_back(std::move(cc));
  }
  for (std::size_t j = 0; j < r.parameters.size(); ++j) {
    if (!r.parameters[j].varies) continue;
    std::vector<double> xj;
    for (const CampaignDraw& d : r.draws) xj.push_back(d.values[j]);
    r.sensitivity.push_back({r.parameters[j].name, spearman(xj, contour), spearman(xj, lag)});
  }
  std::stable_sort(r.sensitivity.begin(), r.sensitivity.end(),
                   [](const CampaignSensitivity& a, const CampaignSensitivity& b) {
                     const double x = std::isnan(a.rho_contour) ? -1.0 : std::abs(a.rho_contour);
                     const double y = std::isnan(b.rho_contour) ? -1.0 : std::abs(b.rho_contour);
                     return x > y;
                   });
  std::vector<std::int64_t> order(r.draws.size());
  std::iota(order.begin(), order.end(), std::int64_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::int64_t a, std::int64_t b) {
    return contour[static_cast<std::size_t>(a)] > contour[static_cast<std::size_t>(b)];
  });
  order.resize(std::min<std::size_t>(order.size(), 5));
  r.worst = order;
  const double pct = 100.0 * r.settings.confidence;
  r.message = fmt::format(
      "K* held every limit on {} of {} drawn machines: pass rate {:.1f} % ({:.4g} % confidence "
      "interval [{:.1f}, {:.1f}] %){}{}{}",
      r.passed, n, 100.0 * static_cast<double>(r.passed) / static_cast<double>(n), pct,
      100.0 * r.pass_rate.lower, 100.0 * r.pass_rate.upper,
      r.stopped > 0 ? fmt::format("; {} run(s) stopped", r.stopped) : "",
      r.near_singular > 0 ? fmt::format("; {} draw(s) near a singularity", r.near_singular) : "",
      r.settings.min_pass_rate > 0.0
          ? fmt::format("; the lower bound {} the required {:.1f} %",
                        r.meets_min_pass_rate ? "reaches" : "is below",
                        100.0 * r.settings.min_pass_rate)
          : std::string(r.passed < n ? "; this does not change the exit code ([campaign] "
                                       "min_pass_rate is not set)"
                                     : ""));
  return r;
}

void set_campaign_draws(SpecFile& spec, int draws) {
  if (!spec.verification)
    throw InputError(fmt::format(
        "{}: a campaign runs K* along the [verification] path; the spec has no [verification] "
        "table",
        spec.path));
  if (draws < 1 || draws > kMaxCampaignDraws)
    throw InputError(fmt::format("{}: a campaign of {} draws; it takes 1 to {}", spec.path, draws,
                                 kMaxCampaignDraws));
  if (!spec.campaign) spec.campaign = CampaignSpec{};
  spec.campaign->draws = draws;
}

bool campaign_follows(const SpecFile& spec, const VerificationReport& v) {
  return spec.campaign && v.status != VerificationStatus::kRefusedSingular &&
         v.status != VerificationStatus::kNotSimulated;
}

DiscreteController kstar_controller(const DesignResult& design) {
  if (design.combined.lambda.size() == 0)
    throw InputError("campaign: the design has no combined controller K* to simulate");
  return DiscreteController::from_state_space(design.combined.K_star_discrete,
                                              design.combined.sample_time);
}

std::vector<CampaignController> campaign_controllers(const SpecFile& spec,
                                                     const DesignResult& design) {
  std::vector<CampaignController> out{{"K*", kstar_controller(design)}};
  if (!campaign_of(spec).compare) return out;
  if (design.structured && design.structured->K.rows() == 3 && design.structured->K.cols() == 6 &&
      design.structured->K.allFinite())
    out.push_back(
        {"structured gain", DiscreteController::static_gain(Matrix36d(design.structured->K))});
  for (const SampleResult& smp : design.samples)
    if (smp.usable && smp.K_discrete.n_outputs() == 3 && smp.K_discrete.n_inputs() == 6)
      out.push_back({smp.name, DiscreteController::from_state_space(smp.K_discrete,
                                                                    1.0 / spec.servo_rate_hz)});
  return out;
}

CampaignResult run_campaign(const SpecFile& spec, const DesignResult& design,
                            const std::function<void(std::size_t, std::size_t)>& progress) {
  const CampaignSpec& c = campaign_of(spec);
  std::vector<std::int64_t> indices(static_cast<std::size_t>(c.draws));
  std::iota(indices.begin(), indices.end(), std::int64_t{0});
  const std::vector<CampaignController> ctl = campaign_controllers(spec, design);
  std::vector<DiscreteController> laws;
  std::vector<std::string> names;
  for (std::size_t k = 0; k < ctl.size(); ++k) {
    laws.push_back(ctl[k].law);
    if (k > 0) names.push_back(ctl[k].name);
  }
  return summarize_campaign(spec, run_campaign_draws(spec, laws, indices, c.threads, progress),
                            names);
}

}  // namespace ccs

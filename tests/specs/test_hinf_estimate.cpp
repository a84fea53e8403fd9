// HinfMode::kEstimate is what specs/hinf_norm.h says: labelled uncertified, never above the
// certified bound, attained at its witness frequency, and the certified computation's own
// number whenever that computation's first certificate held. Checked on random hard systems
// (tests/specs/random_systems.h: lightly damped, badly scaled, MIMO, closed loops of unstable
// plants), continuous and discrete, at the searches' two gaps (1e-3 and 1e-6).
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "plant_models/errors.h"
#include "plant_models/stability.h"
#include "plant_models/state_space.h"
#include "random_systems.h"
#include "specs/hinf_norm.h"

namespace {

struct Count {
  int compared = 0, first_try = 0, estimated = 0;
};

void compare_on(const ccs::StateSpace& h, double T, double rel_tol, Count& count) {
  const bool discrete = T > 0.0;
  const ccs::Stability st =
      discrete ? ccs::discrete_stability(h.A) : ccs::continuous_stability(h.A);
  if (!st.stable()) return;  // the generator's rare marginal draw
  ccs::HinfNorm cert;
  ccs::clear_hinf_memo();
  try {
    cert = discrete ? ccs::hinf_norm_discrete(h, T, rel_tol) : ccs::hinf_norm(h, rel_tol);
  } catch (const ccs::NumericalError&) {
    return;  // not certifiable: nothing to compare the estimate with
  }
  ccs::clear_hinf_memo();
  const ccs::HinfNorm est = discrete
                                ? ccs::hinf_norm_discrete(h, T, rel_tol, ccs::HinfMode::kEstimate)
                                : ccs::hinf_norm(h, rel_tol, ccs::HinfMode::kEstimate);
  ++count.compared;
  // Never above the proven bound: both start from the same peak search, and the certified
  // computation only raises its peak when a certificate fails.
  CHECK(est.upper <= cert.upper);
  CHECK(est.lower <= cert.upper);
  if (!est.certified) {
    ++count.estimated;
    CHECK(est.certificate_tries == 0);
    // Attained: sigma_max at the witness is the estimate's lower value (to the rounding of
    // two evaluations of an ill-conditioned resolvent).
    if (std::isfinite(est.peak_frequency) && est.lower > 0.0) {
      const double at = ccs::sigma_max_at(h, est.peak_frequency, T);
      CHECK(std::abs(at - est.lower) <= 1e-6 * est.lower);
    }
  } else {
    // AB13DD gave no peak, or the map is static: the certified computation ran.
    CHECK(est.upper == cert.upper);
  }
  if (cert.certificate_tries == 1) {
    ++count.first_try;
    CHECK(est.upper == cert.upper);  // the same number, to the bit
  }
}

}  // namespace

TEST_CASE("an H-infinity estimate is the certified number whenever the first certificate holds",
          "[specs][hinf][estimate]") {
  for (const double rel_tol : {1e-3, 1e-6}) {
    for (const double T : {0.0, 1e-3}) {
      INFO("rel_tol " << rel_tol << ", T " << T);
      std::mt19937 g(20261224u + static_cast<unsigned>(T > 0.0));
      Count count;
      for (int i = 0; i < 150; ++i) {
        INFO("system " << i);
        compare_on(ccs_test::random_system(g, T).H, T, rel_tol, count);
      }
      // The comparison must have had something to compare: most systems certify at the first
      // try, and most are estimated (not static, AB13DD succeeds).
      CHECK(count.compared >= 120);
      CHECK(count.first_try >= count.compared * 3 / 4);
      CHECK(count.estimated >= count.compared * 3 / 4);
    }
  }
}

TEST_CASE("the memo of norms keeps estimates and certified values apart",
          "[specs][hinf][estimate]") {
  std::mt19937 g(7u);
  ccs::StateSpace h;
  do {
    h = ccs_test::random_system(g).H;
  } while (!ccs::continuous_stability(h.A).stable() || h.n_states() < 2);
  ccs::clear_hinf_memo();
  const ccs::HinfNorm e1 = ccs::hinf_norm(h, 1e-3, ccs::HinfMode::kEstimate);
  const ccs::HinfNorm c1 = ccs::hinf_norm(h, 1e-3);  // after an estimate of the same bytes
  const ccs::HinfNorm e2 = ccs::hinf_norm(h, 1e-3, ccs::HinfMode::kEstimate);
  CHECK_FALSE(e1.certified);
  CHECK(c1.certified);
  CHECK(c1.certificate_tries >= 1);
  CHECK_FALSE(e2.certified);
}

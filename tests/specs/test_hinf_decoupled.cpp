// A map whose parts decouple is measured part by part (specs/hinf_norm.h): on maps assembled
// from independent random hard systems (tests/specs/random_systems.h) with their states,
// inputs and outputs shuffled, decoupled_blocks finds exactly the parts, and the part-by-part
// certified norm agrees with the computation on the whole realization (made one part by a
// coupling of 1e-200, which moves the norm by far less than a rounding) and with sigma_max in
// quadruple precision at its witness. The memo returns what the computation returns.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <algorithm>
#include <numeric>
#include <random>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/state_space.h"
#include "quad_sigma.h"
#include "random_systems.h"
#include "specs/hinf_norm.h"

using Eigen::Index;
using Eigen::MatrixXd;

namespace {

struct Composed {
  ccs::StateSpace H;
  std::vector<ccs::StateSpace> parts;
  std::vector<std::vector<Index>> states, inputs, outputs;  // each part's indices in H
};

std::vector<Index> shuffled(Index n, std::mt19937& g) {
  std::vector<Index> v(static_cast<std::size_t>(n));
  std::iota(v.begin(), v.end(), Index{0});
  std::shuffle(v.begin(), v.end(), g);
  return v;
}

// The block diagonal of `count` random systems, its states, inputs and outputs each put in a
// random order.
Composed compose(std::mt19937& g, int count, double T) {
  Composed c;
  Index n = 0, m = 0, p = 0;
  for (int k = 0; k < count; ++k) {
    c.parts.push_back(ccs_test::random_system(g, T).H);
    n += c.parts.back().n_states(), m += c.parts.back().n_inputs(), p += c.parts.back().n_outputs();
  }
  const std::vector<Index> ps = shuffled(n, g), pm = shuffled(m, g), pp = shuffled(p, g);
  c.H = ccs::StateSpace{MatrixXd::Zero(n, n), MatrixXd::Zero(n, m), MatrixXd::Zero(p, n),
                        MatrixXd::Zero(p, m)};
  Index n0 = 0, m0 = 0, p0 = 0;
  for (const ccs::StateSpace& s : c.parts) {
    std::vector<Index> st, in, out;
    for (Index i = 0; i < s.n_states(); ++i) st.push_back(ps[static_cast<std::size_t>(n0 + i)]);
    for (Index i = 0; i < s.n_inputs(); ++i) in.push_back(pm[static_cast<std::size_t>(m0 + i)]);
    for (Index i = 0; i < s.n_outputs(); ++i) out.push_back(pp[static_cast<std::size_t>(p0 + i)]);
    c.H.A(st, st) = s.A;
    c.H.B(st, in) = s.B;
    c.H.C(out, st) = s.C;
    c.H.D(out, in) = s.D;
    c.states.push_back(st), c.inputs.push_back(in), c.outputs.push_back(out);
    n0 += s.n_states(), m0 += s.n_inputs(), p0 += s.n_outputs();
  }
  return c;
}

std::vector<Index> sorted(std::vector<Index> v) {
  std::sort(v.begin(), v.end());
  return v;
}

}  // namespace

TEST_CASE("decoupled_blocks finds exactly the parts of a shuffled block-diagonal system",
          "[hinf][decoupled][randomized]") {
  std::mt19937 g(20261220);
  for (int trial = 0; trial < 200; ++trial) {
    const Composed c = compose(g, 2 + trial % 3, 0.0);
    const std::vector<ccs::DecoupledBlock> blocks = ccs::decoupled_blocks(c.H);
    INFO("trial " << trial);
    REQUIRE(blocks.size() == c.parts.size());  // each random part is dense: one block each
    for (std::size_t k = 0; k < c.parts.size(); ++k) {
      // The block holding part k's first state holds exactly part k's indices.
      const auto it = std::find_if(blocks.begin(), blocks.end(), [&](const auto& b) {
        return std::find(b.states.begin(), b.states.end(), c.states[k][0]) != b.states.end();
      });
      REQUIRE(it != blocks.end());
      CHECK(it->states == sorted(c.states[k]));
      CHECK(it->inputs == sorted(c.inputs[k]));
      CHECK(it->outputs == sorted(c.outputs[k]));
      // Its subsystem is part k's realization with the states, inputs and outputs in the
      // block's (ascending) order: the same entries, exactly.
      auto order = [](const std::vector<Index>& idx) {  // position in the part of each sorted index
        std::vector<Index> pos(idx.size());
        std::iota(pos.begin(), pos.end(), Index{0});
        std::sort(pos.begin(), pos.end(), [&](Index a, Index b) {
          return idx[static_cast<std::size_t>(a)] < idx[static_cast<std::size_t>(b)];
        });
        return pos;
      };
      const auto os = order(c.states[k]), oi = order(c.inputs[k]), oo = order(c.outputs[k]);
      const ccs::StateSpace& part = c.parts[k];
      CHECK(it->sys.A == part.A(os, os));
      CHECK(it->sys.B == part.B(os, oi));
      CHECK(it->sys.C == part.C(oo, os));
      CHECK(it->sys.D == part.D(oo, oi));
    }
    // Between parts H has no path: its response there is exactly zero.
    const Eigen::MatrixXcd gh = ccs::freq_response(c.H, 41.0);
    for (std::size_t a = 0; a < c.parts.size(); ++a)
      for (std::size_t b = 0; b < c.parts.size(); ++b)
        if (a != b) CHECK(gh(c.outputs[a], c.inputs[b]).cwiseAbs().maxCoeff() == 0.0);
  }
}

TEST_CASE("Hinf part by part agrees with the whole realization and the quad-precision witness",
          "[hinf][decoupled][randomized]") {
  std::mt19937 g(777);
  int compared = 0;
  for (int trial = 0; trial < 120; ++trial) {
    const double T = trial % 2 == 0 ? 0.0 : 1e-3;
    const Composed c = compose(g, 2 + trial % 2, T);
    // Coupled: every other part's first state seen, 1e-200 times, at part 0's first output.
    ccs::StateSpace coupled = c.H;
    for (std::size_t k = 1; k < c.parts.size(); ++k)
      coupled.C(c.outputs[0][0], c.states[k][0]) = 1e-200;
    REQUIRE(ccs::decoupled_blocks(coupled).size() == 1);
    ccs::clear_hinf_memo();
    ccs::HinfNorm parts, whole;
    try {
      parts = T > 0.0 ? ccs::hinf_norm_discrete(c.H, T) : ccs::hinf_norm(c.H);
      whole = T > 0.0 ? ccs::hinf_norm_discrete(coupled, T) : ccs::hinf_norm(coupled);
    } catch (const ccs::NumericalError&) {
      continue;  // an uncertifiable part (refused, never a false value): not a comparison
    } catch (const ccs::InputError&) {
      continue;  // the generator's rare marginal draw
    }
    ++compared;
    INFO("trial " << trial << ": parts [" << parts.lower << ", " << parts.upper << "], whole ["
                  << whole.lower << ", " << whole.upper << "]");
    CHECK(parts.lower <= parts.upper);
    CHECK(parts.lower <= whole.upper * (1.0 + 1e-15));
    CHECK(whole.lower <= parts.upper * (1.0 + 1e-15));
    if (std::isfinite(parts.peak_frequency)) {
      const double at = ccs_test::sigma_max_quad(ccs::balanced(c.H), parts.peak_frequency, T);
      CHECK(at <= parts.upper * (1.0 + 1e-15));
      CHECK(std::abs(at - parts.lower) <= 1e-6 * parts.lower);
    }
  }
  CHECK(compared >= 100);
}

TEST_CASE("The Hinf memo returns exactly what the computation returns", "[hinf][decoupled]") {
  std::mt19937 g(99);
  for (int trial = 0; trial < 20; ++trial) {
    const Composed c = compose(g, 3, 0.0);
    ccs::clear_hinf_memo();
    ccs::HinfNorm first;
    try {
      first = ccs::hinf_norm(c.H);
    } catch (const std::runtime_error&) {
      continue;
    }
    const ccs::HinfNorm again = ccs::hinf_norm(c.H);  // from the memo
    ccs::clear_hinf_memo();
    const ccs::HinfNorm cold = ccs::hinf_norm(c.H);  // computed again
    for (const ccs::HinfNorm* r : {&again, &cold}) {
      CHECK(r->lower == first.lower);
      CHECK(r->upper == first.upper);
      CHECK(r->peak_frequency == first.peak_frequency);
      CHECK(r->certificate_tries == first.certificate_tries);
    }
  }
}

TEST_CASE("Hinf of a decoupled map is refused when a part outside the map is unstable",
          "[hinf][decoupled]") {
  // Part 1 (x2) has no input and no output, but its pole at +1 makes the map's realization
  // unstable; stability is judged on the whole A, as for any map.
  ccs::StateSpace h{MatrixXd::Zero(2, 2), MatrixXd::Zero(2, 1), MatrixXd::Zero(1, 2),
                    MatrixXd::Zero(1, 1)};
  h.A(0, 0) = -2.0, h.A(1, 1) = 1.0;
  h.B(0, 0) = 1.0, h.C(0, 0) = 3.0;
  REQUIRE(ccs::decoupled_blocks(h).size() == 2);
  CHECK_THROWS_AS(ccs::hinf_norm(h), ccs::InputError);
  h.A(1, 1) = -1.0;
  const ccs::HinfNorm r = ccs::hinf_norm(h);
  CHECK(r.lower == Approx(1.5).epsilon(1e-12));  // 3 / (s + 2) peaks at DC
  CHECK(r.upper >= 1.5);
}

// FrequencyResponse (plant_models/frequency_response.h), its storage reused from point to
// point, against a long-double reference and a one-point Eigen LU on the project's
// random hard systems (tests/specs/random_systems.h: lightly damped, badly scaled, MIMO, LQR
// loops of unstable plants), at continuous and discrete points, and against the closed form
// of a lightly damped mode.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <random>

#include "../specs/random_systems.h"
#include "plant_models/frequency_response.h"
#include "plant_models/state_space.h"

using Eigen::MatrixXd;

namespace {

// C (s I - A)^-1 B + D in long double (Gaussian elimination with partial pivoting): the
// reference, ~2000 times finer than double, independent of the code under test.
Eigen::MatrixXcd reference_response(const ccs::StateSpace& h, std::complex<double> s) {
  using L = long double;
  using CL = std::complex<L>;
  const Eigen::Index n = h.n_states(), m = h.n_inputs(), p = h.n_outputs();
  Eigen::Matrix<CL, Eigen::Dynamic, Eigen::Dynamic> M(n, n), X(n, m);
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = 0; i < n; ++i)
      M(i, j) = CL(-static_cast<L>(h.A(i, j))) + (i == j ? CL(s.real(), s.imag()) : CL(0));
  for (Eigen::Index j = 0; j < m; ++j)
    for (Eigen::Index i = 0; i < n; ++i) X(i, j) = CL(static_cast<L>(h.B(i, j)));
  for (Eigen::Index k = 0; k < n; ++k) {
    Eigen::Index piv = k;
    for (Eigen::Index i = k + 1; i < n; ++i)
      if (std::abs(M(i, k)) > std::abs(M(piv, k))) piv = i;
    M.row(k).swap(M.row(piv));
    X.row(k).swap(X.row(piv));
    for (Eigen::Index i = k + 1; i < n; ++i) {
      const CL l = M(i, k) / M(k, k);
      for (Eigen::Index j = k; j < n; ++j) M(i, j) -= l * M(k, j);
      for (Eigen::Index j = 0; j < m; ++j) X(i, j) -= l * X(k, j);
    }
  }
  for (Eigen::Index k = n - 1; k >= 0; --k)
    for (Eigen::Index j = 0; j < m; ++j) {
      CL acc = X(k, j);
      for (Eigen::Index i = k + 1; i < n; ++i) acc -= M(k, i) * X(i, j);
      X(k, j) = acc / M(k, k);
    }
  Eigen::MatrixXcd G(p, m);
  for (Eigen::Index i = 0; i < p; ++i)
    for (Eigen::Index j = 0; j < m; ++j) {
      CL acc = CL(static_cast<L>(h.D(i, j)));
      for (Eigen::Index k = 0; k < n; ++k) acc += static_cast<L>(h.C(i, k)) * X(k, j);
      G(i, j) =
          std::complex<double>(static_cast<double>(acc.real()), static_cast<double>(acc.imag()));
    }
  return G;
}

// C (s I - A)^-1 B + D by Eigen's LU written here, one point at a time (the baseline accuracy
// of a double-precision LU at that point).
Eigen::MatrixXcd lu_response(const ccs::StateSpace& h, std::complex<double> s) {
  Eigen::MatrixXcd M = -h.A.cast<std::complex<double>>();
  M.diagonal().array() += s;
  return h.C.cast<std::complex<double>>() *
             M.partialPivLu().solve(h.B.cast<std::complex<double>>()) +
         h.D.cast<std::complex<double>>();
}

}  // namespace

// Accuracy: within 1e-12 of the long-double reference, or no worse than twice a one-point
// Eigen LU's error where the point itself is that ill-conditioned. (Two faster evaluations failed
// this: an orthogonal Hessenberg reduction, up to 1e-8 relative at low frequencies of multi-scale
// systems, and an elimination written out by hand, up to 55 times the LU's error.)
TEST_CASE("FrequencyResponse is as accurate as the LU evaluation on random badly scaled systems",
          "[frequency_response][randomized]") {
  std::mt19937 g(1215);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int trial = 0; trial < 300; ++trial) {
    const ccs::StateSpace sys = ccs_test::random_system(g).H;
    const ccs::StateSpace bal = ccs::balanced(sys);
    const ccs::FrequencyResponse fr(bal);
    for (int k = 0; k < 20; ++k) {
      const double w = std::pow(10.0, -3.0 + 8.0 * U(g));
      const Eigen::MatrixXcd ref = reference_response(bal, {0.0, w});
      const Eigen::MatrixXcd lu = lu_response(bal, {0.0, w});
      const Eigen::MatrixXcd got = fr.at(std::complex<double>(0.0, w));
      INFO("trial " << trial << ", n = " << sys.n_states() << ", w = " << w);
      REQUIRE(got.rows() == ref.rows());
      REQUIRE(got.cols() == ref.cols());
      CHECK((got - ref).norm() <= std::max(1e-12 * ref.norm(), 2.0 * (lu - ref).norm()));
    }
    // A discrete point e^{j theta} of the same matrices (as a discrete system would be read).
    const ccs::StateSpace dsys = ccs::discretize_zoh(sys, 1e-4);
    const ccs::FrequencyResponse dfr(dsys);
    const double theta = 0.3 * (1.0 + U(g));
    const std::complex<double> z = std::polar(1.0, theta);
    const Eigen::MatrixXcd dlu = lu_response(dsys, z);
    const Eigen::MatrixXcd dref = reference_response(dsys, z);
    CHECK((dfr.at(z) - dref).norm() <= std::max(1e-12 * dref.norm(), 2.0 * (dlu - dref).norm()));
  }
}

TEST_CASE("FrequencyResponse of a lightly damped mode matches its closed form at resonance",
          "[frequency_response]") {
  // G(s) = w0^2 / (s^2 + 2 zeta w0 s + w0^2), zeta = 1e-5, in companion form.
  const double w0 = 3.0e3, zeta = 1e-5;
  ccs::StateSpace sys{MatrixXd(2, 2), MatrixXd(2, 1), MatrixXd(1, 2), MatrixXd::Zero(1, 1)};
  sys.A << 0.0, 1.0, -w0 * w0, -2.0 * zeta * w0;
  sys.B << 0.0, w0 * w0;
  sys.C << 1.0, 0.0;
  const ccs::FrequencyResponse fr(sys);
  for (double w : {0.0, 0.5 * w0, w0 * std::sqrt(1.0 - 2.0 * zeta * zeta), w0, 2.0 * w0}) {
    const std::complex<double> s(0.0, w);
    const std::complex<double> exact = w0 * w0 / (s * s + 2.0 * zeta * w0 * s + w0 * w0);
    CHECK(std::abs(fr.at(s)(0, 0) - exact) <= 1e-10 * std::abs(exact));
  }
  // A static system is its feedthrough.
  const ccs::FrequencyResponse st(ccs::StateSpace::gain(MatrixXd::Constant(2, 3, 1.5)));
  CHECK((st.at({0.0, 7.0}) - Eigen::MatrixXcd::Constant(2, 3, 1.5)).norm() == 0.0);
}

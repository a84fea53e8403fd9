#pragma once
// Internal to specs/ and its tests: the matrix exponential of the step peak's and the
// peak-to-peak norm's march (specs/measures.cpp), callable on its own so that the tests can
// compare it with a quadruple-precision one.

#include <Eigen/Core>

#include "specs/detail/double_double.h"

namespace ccs::specs_detail {

/// e^M to about eps of |e^M| elementwise (hi, the rounded value; hi + lo to ~1e-25 of
/// ||e^M|| on the tests' coupled stiff matrices). Eigen's scaling and squaring rounds its Pade
/// approximant of M / 2^s and squares it s times, and each squaring doubles the relative error
/// it is given (d(X^2) = X dX + dX X): its result is off by ~2^s eps ~ eps ||M||_1 of itself.
/// On a stiff loop ||M|| is the fast modes' while the slow modes are what the response shows:
/// at ||M|| = 2e7 the slow block came out 3.5e-10 high against 40-digit arithmetic. Here the
/// approximant (a Taylor series of M / 2^s, ||M / 2^s||_1 <= 1/8, until a term is 1e-36 of the
/// sum) and the squarings are in double-double, so the doubling acts on errors of ~1e-32.
/// With ||M||_1 <= 1/8 (no squaring) Eigen's own approximant is returned (lo = 0). The same
/// as accurate_exp(M, 1) below.
/// @throws NumericalError if M holds NaN or inf or ||M||_1 > 1e300.
[[nodiscard]] DD accurate_exp(const Eigen::MatrixXd& M);

/// e^{A t} as accurate_exp(A t), without rounding the product A t: it is carried as A t / 2^s
/// = hi + lo exactly (fma's remainder; barring underflow of tiny entries) into the Taylor
/// series. A growing e^{At} may overflow to inf (the callers' e^{At} decay: A is Hurwitz, t >= 0).
/// On a stiff loop whose modes are coupled, fl(A t) alone moves the slow response by ~eps ||A t||
/// (e^{fl(At)} was up to 2.3e-8 of max |e^{At}| off on the tests' coupled stiff matrices, this form
/// within 1e-27 ||A t||_1).
/// @throws NumericalError if A or t holds NaN or inf or ||A t||_1 > 1e300.
[[nodiscard]] DD accurate_exp(const Eigen::MatrixXd& A, double t);

}  // namespace ccs::specs_detail

#pragma once
// The frequency response of one system at many points (plant_models/state_space.h has the
// one-point freq_response). Its own header: Eigen's LU stays out of the header every target
// includes.

#include <Eigen/Core>
#include <Eigen/LU>
#include <complex>

#include "plant_models/state_space.h"

namespace ccs {

/// The frequency response of one system at many points, and the project's one evaluation of it
/// (freq_response is one point of it): LU with partial pivoting of s I - A, the most accurate
/// on the graded, badly scaled loops here (an orthogonal Hessenberg reduction loses up to 1e-8
/// relative on them), with the matrices converted to complex once and the factorization's
/// storage reused from point to point. Not thread-safe (it keeps that storage): one object per
/// thread.
class FrequencyResponse {
 public:
  explicit FrequencyResponse(const StateSpace& sys);
  /// C (s I - A)^-1 B + D at the complex point s: s = j w gives the continuous response at w
  /// rad/s, s = e^{j theta} the discrete one at theta rad/sample. Non-finite entries if s is a
  /// pole (as freq_response).
  [[nodiscard]] Eigen::MatrixXcd at(std::complex<double> s) const;

 private:
  Eigen::MatrixXcd A_, B_, C_, D_;  // -A, B, C, D
  mutable Eigen::MatrixXcd M_, X_;  // storage: s I - A and the solution
  mutable Eigen::PartialPivLU<Eigen::MatrixXcd> lu_;
};

}  // namespace ccs

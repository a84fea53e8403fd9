#pragma once
// sigma_max(H(z)) in quadruple precision (GCC __float128, libquadmath): the reference for
// the randomized H-infinity test where (z I - A) is so ill-conditioned (1e12) that even an
// extended-precision evaluation cannot tell a certified bound from the norm at 1e-10.
// Gaussian elimination with partial pivoting on (z I - A) X = B, then the largest eigenvalue
// of G^H G (at most 3 x 3 here) by power iteration. Independent of the code under test.

#include <quadmath.h>

#include <complex>
#include <vector>

#include "plant_models/state_space.h"

namespace ccs_test {

inline double sigma_max_quad(const ccs::StateSpace& h, double w, double T = 0.0) {
  using Q = __float128;
  using CQ = std::complex<Q>;
  const int n = static_cast<int>(h.n_states()), m = static_cast<int>(h.n_inputs()),
            p = static_cast<int>(h.n_outputs());
  const CQ z = T > 0.0 ? CQ(cosq(Q(w) * Q(T)), sinq(Q(w) * Q(T))) : CQ(Q(0), Q(w));
  std::vector<CQ> M(static_cast<std::size_t>(n * n)), X(static_cast<std::size_t>(n * m));
  auto at = [n](std::vector<CQ>& v, int i, int j) -> CQ& {
    return v[static_cast<std::size_t>(i + n * j)];
  };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) at(M, i, j) = CQ(Q(-h.A(i, j)), Q(0)) + (i == j ? z : CQ(0));
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) at(X, i, j) = CQ(Q(h.B(i, j)), Q(0));
  auto mag2 = [](const CQ& c) { return c.real() * c.real() + c.imag() * c.imag(); };
  for (int k = 0; k < n; ++k) {
    int piv = k;
    for (int i = k + 1; i < n; ++i)
      if (mag2(at(M, i, k)) > mag2(at(M, piv, k))) piv = i;
    if (piv != k) {
      for (int j = 0; j < n; ++j) std::swap(at(M, k, j), at(M, piv, j));
      for (int j = 0; j < m; ++j) std::swap(at(X, k, j), at(X, piv, j));
    }
    for (int i = k + 1; i < n; ++i) {
      const CQ f = at(M, i, k) / at(M, k, k);
      for (int j = k; j < n; ++j) at(M, i, j) -= f * at(M, k, j);
      for (int j = 0; j < m; ++j) at(X, i, j) -= f * at(X, k, j);
    }
  }
  for (int j = 0; j < m; ++j)
    for (int i = n - 1; i >= 0; --i) {
      CQ acc = at(X, i, j);
      for (int k = i + 1; k < n; ++k) acc -= at(M, i, k) * at(X, k, j);
      at(X, i, j) = acc / at(M, i, i);
    }
  std::vector<CQ> G(static_cast<std::size_t>(p * m));
  for (int i = 0; i < p; ++i)
    for (int j = 0; j < m; ++j) {
      CQ acc(Q(h.D(i, j)), Q(0));
      for (int k = 0; k < n; ++k) acc += CQ(Q(h.C(i, k)), Q(0)) * at(X, k, j);
      G[static_cast<std::size_t>(i + p * j)] = acc;
    }
  // lambda_max(G^H G) by cyclic Jacobi on the real symmetric embedding [Re -Im; Im Re]
  // (2m x 2m, every eigenvalue twice), which converges quadratically.
  const int r = 2 * m;
  std::vector<Q> S(static_cast<std::size_t>(r * r), Q(0));
  auto s_at = [r, &S](int i, int j) -> Q& { return S[static_cast<std::size_t>(i + r * j)]; };
  for (int a = 0; a < m; ++a)
    for (int b = 0; b < m; ++b) {
      CQ acc(0);
      for (int i = 0; i < p; ++i)
        acc += std::conj(G[static_cast<std::size_t>(i + p * a)]) *
               G[static_cast<std::size_t>(i + p * b)];
      s_at(a, b) = acc.real();
      s_at(a + m, b + m) = acc.real();
      s_at(a + m, b) = acc.imag();
      s_at(a, b + m) = -acc.imag();
    }
  for (int sweep = 0; sweep < 60; ++sweep) {
    Q off = 0;
    for (int i = 0; i < r; ++i)
      for (int j = i + 1; j < r; ++j) off += s_at(i, j) * s_at(i, j);
    if (off == 0) break;
    for (int i = 0; i < r; ++i)
      for (int j = i + 1; j < r; ++j) {
        if (s_at(i, j) == 0) continue;
        const Q theta = (s_at(j, j) - s_at(i, i)) / (2 * s_at(i, j));
        const Q t = (theta >= 0 ? Q(1) : Q(-1)) / (fabsq(theta) + sqrtq(theta * theta + 1));
        const Q c = 1 / sqrtq(t * t + 1), sn = t * c;
        for (int k = 0; k < r; ++k) {  // columns i, j
          const Q ki = s_at(k, i), kj = s_at(k, j);
          s_at(k, i) = c * ki - sn * kj;
          s_at(k, j) = sn * ki + c * kj;
        }
        for (int k = 0; k < r; ++k) {  // rows i, j
          const Q ik = s_at(i, k), jk = s_at(j, k);
          s_at(i, k) = c * ik - sn * jk;
          s_at(j, k) = sn * ik + c * jk;
        }
      }
  }
  Q lambda = 0;
  for (int i = 0; i < r; ++i) lambda = s_at(i, i) > lambda ? s_at(i, i) : lambda;
  return static_cast<double>(sqrtq(lambda));
}

}  // namespace ccs_test

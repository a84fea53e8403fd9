#pragma once
// Random Riccati problems that decouple into parts (for the part-by-part solves of
// lqr/care.cpp and lqr/dare.cpp): 2 or 3 parts of 1-4 states and 1-2 inputs, each with its own
// A block (from the caller), dense B, Q = 10^(0..8) (L L' + I) and R = L L' + I, the states and
// the inputs interleaved by random permutations. Deterministic for a generator state.

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <catch2/catch.hpp>

namespace ccs_test {

struct DecoupledRiccati {
  Eigen::MatrixXd A, B, Q, R;
  std::vector<int> state_part, input_part;  // the part of each state and input

  // Q with one coupling entry of 1e-300 between parts 0 and 1: the same problem to 1e-300,
  // solved as one.
  Eigen::MatrixXd coupled_q() const {
    Eigen::MatrixXd Qc = Q;
    int a = 0, b = 0;
    while (state_part[static_cast<std::size_t>(a)] != 0) ++a;
    while (state_part[static_cast<std::size_t>(b)] != 1) ++b;
    Qc(a, b) = Qc(b, a) = 1e-300;
    return Qc;
  }

  // Every entry of P and K between two parts is an exact zero.
  void check_block_diagonal(const Eigen::MatrixXd& P, const Eigen::MatrixXd& K) const {
    const auto n = static_cast<Eigen::Index>(state_part.size());
    const auto m = static_cast<Eigen::Index>(input_part.size());
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index i = 0; i < n; ++i)
        if (input_part[static_cast<std::size_t>(j)] != state_part[static_cast<std::size_t>(i)])
          CHECK(K(j, i) == 0.0);
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index i = 0; i < n; ++i)
        if (state_part[static_cast<std::size_t>(i)] != state_part[static_cast<std::size_t>(j)])
          CHECK(P(i, j) == 0.0);
  }
};

// block_a(g, k, nk): part k's nk x nk A block.
template <class BlockA>
DecoupledRiccati random_decoupled_riccati(std::mt19937& g, int parts, BlockA&& block_a) {
  using Eigen::MatrixXd;
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  const auto rnd = [&](int r, int c) {
    return MatrixXd(MatrixXd::NullaryExpr(r, c, [&] { return U(g); }));
  };
  std::vector<int> ns, ms;
  int n = 0, m = 0;
  for (int k = 0; k < parts; ++k) {
    ns.push_back(1 + static_cast<int>(g() % 4));
    ms.push_back(1 + static_cast<int>(g() % 2));
    n += ns.back(), m += ms.back();
  }
  DecoupledRiccati d;
  d.A = MatrixXd::Zero(n, n), d.B = MatrixXd::Zero(n, m), d.Q = MatrixXd::Zero(n, n),
  d.R = MatrixXd::Zero(m, m);
  std::vector<int> part_of_state, part_of_input;
  for (int k = 0, i0 = 0, j0 = 0; k < parts;
       i0 += ns[static_cast<std::size_t>(k)], j0 += ms[static_cast<std::size_t>(k)], ++k) {
    const int nk = ns[static_cast<std::size_t>(k)], mk = ms[static_cast<std::size_t>(k)];
    d.A.block(i0, i0, nk, nk) = block_a(g, k, nk);
    d.B.block(i0, j0, nk, mk) = rnd(nk, mk);
    const MatrixXd Lq = rnd(nk, nk);
    d.Q.block(i0, i0, nk, nk) = std::pow(10.0, 8.0 * (0.5 + 0.5 * U(g))) *
                                (Lq * Lq.transpose() + MatrixXd::Identity(nk, nk));
    const MatrixXd Lr = rnd(mk, mk);
    d.R.block(j0, j0, mk, mk) = Lr * Lr.transpose() + MatrixXd::Identity(mk, mk);
    for (int i = 0; i < nk; ++i) part_of_state.push_back(k);
    for (int j = 0; j < mk; ++j) part_of_input.push_back(k);
  }
  Eigen::PermutationMatrix<Eigen::Dynamic> ps(n), pi(m);
  ps.setIdentity();
  pi.setIdentity();
  std::shuffle(ps.indices().data(), ps.indices().data() + n, g);
  std::shuffle(pi.indices().data(), pi.indices().data() + m, g);
  d.A = ps * d.A * ps.transpose();
  d.Q = ps * d.Q * ps.transpose();
  d.B = ps * d.B * pi.transpose();
  d.R = pi * d.R * pi.transpose();
  d.state_part.assign(static_cast<std::size_t>(n), 0);
  d.input_part.assign(static_cast<std::size_t>(m), 0);
  for (int i = 0; i < n; ++i)
    d.state_part[static_cast<std::size_t>(ps.indices()(i))] =
        part_of_state[static_cast<std::size_t>(i)];
  for (int j = 0; j < m; ++j)
    d.input_part[static_cast<std::size_t>(pi.indices()(j))] =
        part_of_input[static_cast<std::size_t>(j)];
  return d;
}

}  // namespace ccs_test

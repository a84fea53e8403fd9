#pragma once
// Continuous-time LTI systems in state-space form, x_dot = A x + B u, y = C x + D u.
// Sizes are run-time (Eigen::MatrixXd): n_x states, n_u inputs, n_y outputs. A static gain
// is a StateSpace with n_x = 0 and D = the gain. Units are those of the signals.

#include <Eigen/Core>
#include <string>
#include <vector>

namespace ccs {

struct StateSpace {
  Eigen::MatrixXd A;  // n_x x n_x
  Eigen::MatrixXd B;  // n_x x n_u
  Eigen::MatrixXd C;  // n_y x n_x
  Eigen::MatrixXd D;  // n_y x n_u

  [[nodiscard]] Eigen::Index n_states() const { return A.rows(); }
  [[nodiscard]] Eigen::Index n_inputs() const { return D.cols(); }
  [[nodiscard]] Eigen::Index n_outputs() const { return D.rows(); }
  [[nodiscard]] bool is_static() const { return A.rows() == 0; }

  /// A static gain y = D u.
  [[nodiscard]] static StateSpace gain(const Eigen::MatrixXd& D);

  /// Throws InputError naming `what` if the four matrices do not fit together or hold
  /// NaN/inf, e.g. "plant: B has 3 rows but A is 4 x 4".
  void validate(const std::string& what) const;
};

/// Eigenvalues of A (the poles before any cancellation).
[[nodiscard]] Eigen::VectorXcd poles(const StateSpace& sys);

/// Largest real part of the poles; -inf for a static system.
[[nodiscard]] double max_real_pole(const StateSpace& sys);

/// DC gain D - C A^-1 B. Throws NumericalError if A is singular (pole at the origin).
[[nodiscard]] Eigen::MatrixXd dc_gain(const StateSpace& sys);

/// Frequency response C (jw I - A)^-1 B + D at w rad/s.
[[nodiscard]] Eigen::MatrixXcd freq_response(const StateSpace& sys, double w);

/// Series connection: y = g2(g1(u)).
[[nodiscard]] StateSpace series(const StateSpace& g1, const StateSpace& g2);

/// Sum y = a g1(u) + b g2(u) (block-diagonal states). Inputs and outputs must match.
[[nodiscard]] StateSpace parallel(const StateSpace& g1, const StateSpace& g2, double a = 1.0,
                                  double b = 1.0);

/// Minimal realization: removes uncontrollable and unobservable states (SLICOT TB01PD,
/// staircase form with balancing) with relative tolerance `tol` (0 = SLICOT default). A system
/// that decouples exactly (decoupled_blocks) is reduced part by part and keeps its exact zeros
/// between the parts.
[[nodiscard]] StateSpace minimal_realization(const StateSpace& sys, double tol = 0.0);

/// The same system balanced: the diagonal similarity SLICOT TB01ID chooses to equalize the row
/// and column norms of [A B; C 0], with its factors (powers of 10) rounded to powers of two and
/// applied exactly (A -> S^-1 A S, B -> S^-1 B, C -> C S), so that gains of 1e7 and outputs of
/// 1e-7 in one model cost no accuracy and the transfer function is unchanged to the last bit.
[[nodiscard]] StateSpace balanced(const StateSpace& sys);

/// The diagonal S (powers of two, one per state) of that balancing: balanced(sys) has
/// A -> S^-1 A S, B -> S^-1 B, C -> C S. Ones when the system is static or cannot be scaled.
[[nodiscard]] Eigen::VectorXd balancing_scaling(const StateSpace& sys);

/// One structurally decoupled part of a system (see decoupled_blocks): the indices it owns in
/// the original system and its subsystem A(states, states), B(states, inputs),
/// C(outputs, states), D(outputs, inputs), entries copied exactly.
struct DecoupledBlock {
  std::vector<Eigen::Index> states, inputs, outputs;  // ascending
  StateSpace sys;
};

/// The structurally decoupled parts of sys: the connected components of the graph whose nodes
/// are the states, inputs and outputs and whose edges are the nonzero entries of A, B, C and D
/// (exact zeros only, no tolerance). Every entry coupling two components is an exact zero, so
/// after permuting inputs and outputs H(s) = blockdiag(H_k(s)) exactly, e.g. the three
/// decoupled axes of a diagonal gain on the Frenet-frame error plant. A part with no input or
/// no output contributes nothing to the map (its states are uncontrollable or unobservable).
/// Every state, input and output is in exactly one part; parts are ordered by their smallest
/// node (states first, then inputs, then outputs). One part when nothing decouples.
[[nodiscard]] std::vector<DecoupledBlock> decoupled_blocks(const StateSpace& sys);

/// Zero-order-hold discretization with sample time T (s): x[k+1] = Ad x[k] + Bd u[k],
/// y[k] = C x[k] + D u[k], with [Ad Bd; 0 I] = expm([A B; 0 0] T). Exact for inputs held
/// constant over each sample. The exponential is taken with the states balanced and each input
/// column scaled to A T's size by powers of two (exact), so Ad and Bd do not depend on the
/// states' or inputs' units (tested with input scales 1e-8..1e8 to 1e-13). Throws InputError if
/// T <= 0, NumericalError if the exponential overflows.
[[nodiscard]] StateSpace discretize_zoh(const StateSpace& sys, double T);

}  // namespace ccs

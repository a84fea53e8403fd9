#include "plant_models/generalized_plant.h"

#include <fmt/format.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <set>

#include "plant_models/errors.h"
#include "plant_models/stability.h"

namespace ccs {

namespace {

void check_names(const std::vector<std::string>& names, Eigen::Index expected, const char* what) {
  if (static_cast<Eigen::Index>(names.size()) != expected)
    throw InputError(fmt::format("plant: {} channel names given for {} {} channels", names.size(),
                                 expected, what));
  std::set<std::string> seen;
  for (const auto& n : names) {
    if (n.empty()) throw InputError(fmt::format("plant: an empty {} channel name", what));
    if (!seen.insert(n).second)
      throw InputError(fmt::format("plant: {} channel name '{}' appears twice", what, n));
  }
}

void check_block(const Eigen::MatrixXd& m, Eigen::Index rows, Eigen::Index cols, const char* name) {
  if (m.rows() != rows || m.cols() != cols)
    throw InputError(
        fmt::format("plant: incompatible dimensions of {}; expected ({}, {}) but found ({}, {})",
                    name, rows, cols, m.rows(), m.cols()));
  if (!m.allFinite()) throw InputError(fmt::format("plant: {} holds NaN or inf", name));
}

}  // namespace

void GeneralizedPlant::validate() const {
  const auto nx = A.rows(), nw = B_w.cols(), nu = B_u.cols(), nz = C_z.rows(), ny = C_y.rows();
  check_block(A, nx, nx, "A");
  check_block(B_w, nx, nw, "B_w");
  check_block(B_u, nx, nu, "B_u");
  check_block(C_z, nz, nx, "C_z");
  check_block(D_zw, nz, nw, "D_zw");
  check_block(D_zu, nz, nu, "D_zu");
  check_block(C_y, ny, nx, "C_y");
  check_block(D_yw, ny, nw, "D_yw");
  check_block(D_yu, ny, nu, "D_yu");
  check_names(w_names, nw, "w");
  check_names(u_names, nu, "u");
  check_names(z_names, nz, "z");
  check_names(y_names, ny, "y");
  if (!z_units.empty() && static_cast<Eigen::Index>(z_units.size()) != nz)
    throw InputError(fmt::format("plant: {} z units given for {} z channels", z_units.size(), nz));
}

GeneralizedPlant frenet_error_plant(const FrenetErrorParams& p) {
  if (!(p.m_eff > 0.0) || !std::isfinite(p.m_eff))
    throw InputError(
        fmt::format("frenet_error: m_eff must be a finite mass > 0 kg, found {}", p.m_eff));
  if (!(p.noise_eps >= 0.0) || !(p.noise_eps_dot >= 0.0))
    throw InputError("frenet_error: noise scales must be >= 0");
  const Eigen::MatrixXd I3 = Eigen::MatrixXd::Identity(3, 3);
  const bool noise = p.noise_eps > 0.0 || p.noise_eps_dot > 0.0;
  const Eigen::Index nw = noise ? 9 : 3;

  GeneralizedPlant g;
  g.kind = "frenet_error";
  g.A = Eigen::MatrixXd::Zero(6, 6);
  g.A.topRightCorner(3, 3) = I3;  // d/dt eps = eps_dot
  g.B_w = Eigen::MatrixXd::Zero(6, nw);
  g.B_w.block(3, 0, 3, 3) = I3;  // eps_ddot = ... + d   (Eq. 40)
  g.B_u = Eigen::MatrixXd::Zero(6, 3);
  g.B_u.bottomRows(3) = -I3;  // eps_ddot = -u + ...  (Eq. 40)

  // z = [eps (3); eps_dot (3); u (3); f = m_eff u (3)]
  g.C_z = Eigen::MatrixXd::Zero(12, 6);
  g.C_z.topRows(6) = Eigen::MatrixXd::Identity(6, 6);
  g.D_zw = Eigen::MatrixXd::Zero(12, nw);
  g.D_zu = Eigen::MatrixXd::Zero(12, 3);
  g.D_zu.block(6, 0, 3, 3) = I3;
  g.D_zu.block(9, 0, 3, 3) = p.m_eff * I3;

  g.C_y = Eigen::MatrixXd::Identity(6, 6);
  g.D_yw = Eigen::MatrixXd::Zero(6, nw);
  if (noise) {
    g.D_yw.block(0, 3, 3, 3) = p.noise_eps * I3;
    g.D_yw.block(3, 6, 3, 3) = p.noise_eps_dot * I3;
  }
  g.D_yu = Eigen::MatrixXd::Zero(6, 3);

  g.w_names = {"d_t", "d_n", "d_b"};
  if (noise)
    for (const char* n :
         {"v_eps_t", "v_eps_n", "v_eps_b", "v_eps_dot_t", "v_eps_dot_n", "v_eps_dot_b"})
      g.w_names.emplace_back(n);
  g.u_names = {"u_t", "u_n", "u_b"};
  g.z_names = {"eps_t", "eps_n", "eps_b", "eps_dot_t", "eps_dot_n", "eps_dot_b",
               "u_t",   "u_n",   "u_b",   "f_t",       "f_n",       "f_b"};
  g.z_units = {"m", "m", "m", "m/s", "m/s", "m/s", "m/s^2", "m/s^2", "m/s^2", "N", "N", "N"};
  g.y_names = {"eps_t", "eps_n", "eps_b", "eps_dot_t", "eps_dot_n", "eps_dot_b"};
  g.validate();
  return g;
}

int channel_index(const std::vector<std::string>& names, const std::string& name) {
  const auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}

ClosedLoop closed_loop(const GeneralizedPlant& P, const StateSpace& K) {
  K.validate("controller");
  if (K.n_outputs() != P.n_u() || K.n_inputs() != P.n_y())
    throw InputError(fmt::format(
        "closed_loop: incompatible dimensions of the controller; expected {} outputs x {} inputs "
        "(n_u x n_y) but found {} x {}",
        P.n_u(), P.n_y(), K.n_outputs(), K.n_inputs()));
  const auto nx = P.n_x(), nk = K.n_states(), nu = P.n_u();
  // u = E (D_K C_y x + C_K x_K + D_K D_yw w), E = (I - D_K D_yu)^-1: the loop's algebraic part.
  const Eigen::MatrixXd IminusDD = Eigen::MatrixXd::Identity(nu, nu) - K.D * P.D_yu;
  Eigen::FullPivLU<Eigen::MatrixXd> lu(IminusDD);
  if (!lu.isInvertible())
    throw NumericalError("closed_loop: I - D_K D_yu is singular; the feedback loop is ill-posed");
  const Eigen::MatrixXd E = lu.inverse();
  const Eigen::MatrixXd Ux = E * K.D * P.C_y;   // u from x
  const Eigen::MatrixXd Uk = E * K.C;           // u from x_K
  const Eigen::MatrixXd Uw = E * K.D * P.D_yw;  // u from w
  // y = C_y x + D_yw w + D_yu u
  const Eigen::MatrixXd Yx = P.C_y + P.D_yu * Ux;
  const Eigen::MatrixXd Yk = P.D_yu * Uk;
  const Eigen::MatrixXd Yw = P.D_yw + P.D_yu * Uw;

  ClosedLoop cl;
  StateSpace& H = cl.H;
  H.A.resize(nx + nk, nx + nk);
  H.A << P.A + P.B_u * Ux, P.B_u * Uk, K.B * Yx, K.A + K.B * Yk;
  H.B.resize(nx + nk, P.n_w());
  H.B << P.B_w + P.B_u * Uw, K.B * Yw;
  H.C.resize(P.n_z(), nx + nk);
  H.C << P.C_z + P.D_zu * Ux, P.D_zu * Uk;
  H.D = P.D_zw + P.D_zu * Uw;

  const Stability st = continuous_stability(H.A);
  cl.max_real_pole = st.abscissa;
  cl.internally_stable = st.stable();
  cl.stability = st.status;
  if (!cl.internally_stable)
    cl.message = fmt::format("the closed loop is not internally stable: {}", st.message);
  return cl;
}

SampledLoop sampled_closed_loop(const GeneralizedPlant& P, const StateSpace& Kd, double T) {
  if (!(T > 0.0) || !std::isfinite(T))
    throw InputError(
        fmt::format("sampled_closed_loop: the sample time must be > 0 s; found {}", T));
  const Eigen::Index nx = P.n_x(), nw = P.n_w(), nu = P.n_u(), nz = P.n_z();
  // The plant in balanced state coordinates (an exact power-of-two similarity): every map from
  // w and u to z and y is unchanged, and the matrix exponentials here and in the sampled
  // measures see no 1e-7/1e7 state scaling.
  Eigen::MatrixXd Bwu(nx, nw + nu), Czy(nz + P.n_y(), nx);
  Bwu << P.B_w, P.B_u;
  Czy << P.C_z, P.C_y;
  const StateSpace bal =
      balanced(StateSpace{P.A, Bwu, Czy, Eigen::MatrixXd::Zero(Czy.rows(), nw + nu)});
  SampledLoop L;
  L.T = T;
  L.A = bal.A;
  L.B = bal.B;
  L.C_z = bal.C.topRows(nz);
  L.D_z.resize(P.n_z(), nw + nu);
  L.D_z << P.D_zw, P.D_zu;
  const StateSpace held = discretize_zoh(StateSpace{L.A, L.B, L.C_z, L.D_z}, T);
  // The same loop algebra as closed_loop(), on a plant whose "A" is the transition matrix and
  // whose output is the held vector p = [x; w; u].
  GeneralizedPlant g = P;
  g.A = held.A;
  g.B_w = held.B.leftCols(nw);
  g.B_u = held.B.rightCols(nu);
  g.C_y = bal.C.bottomRows(P.n_y());
  g.C_z = Eigen::MatrixXd::Zero(nx + nw + nu, nx);
  g.C_z.topRows(nx).setIdentity();
  g.D_zw = Eigen::MatrixXd::Zero(nx + nw + nu, nw);
  g.D_zw.middleRows(nx, nw).setIdentity();
  g.D_zu = Eigen::MatrixXd::Zero(nx + nw + nu, nu);
  g.D_zu.bottomRows(nu).setIdentity();
  L.hold = closed_loop(g, Kd).H;
  Eigen::MatrixXd Zp(nz, nx + nw + nu);  // z = [C_z D_zw D_zu] p at t = kT
  Zp << L.C_z, L.D_z;
  L.H = StateSpace{L.hold.A, L.hold.B, Zp * L.hold.C, Zp * L.hold.D};
  const Stability st = discrete_stability(L.H.A);
  L.spectral_radius = st.abscissa;
  L.stable = st.stable();
  L.stability = st.status;
  if (!L.stable)
    L.message = fmt::format("the sampled loop at T = {:.6g} s is not stable: {}", T, st.message);
  return L;
}

StateSpace select_channels(const StateSpace& sys, const std::vector<int>& inputs,
                           const std::vector<int>& outputs) {
  StateSpace s;
  s.A = sys.A;
  s.B.resize(sys.n_states(), static_cast<Eigen::Index>(inputs.size()));
  s.C.resize(static_cast<Eigen::Index>(outputs.size()), sys.n_states());
  s.D.resize(static_cast<Eigen::Index>(outputs.size()), static_cast<Eigen::Index>(inputs.size()));
  for (std::size_t j = 0; j < inputs.size(); ++j) {
    if (inputs[j] < 0 || inputs[j] >= sys.n_inputs())
      throw InputError("select_channels: input index out of range");
    s.B.col(static_cast<Eigen::Index>(j)) = sys.B.col(inputs[j]);
  }
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    if (outputs[i] < 0 || outputs[i] >= sys.n_outputs())
      throw InputError("select_channels: output index out of range");
    s.C.row(static_cast<Eigen::Index>(i)) = sys.C.row(outputs[i]);
    for (std::size_t j = 0; j < inputs.size(); ++j)
      s.D(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) =
          sys.D(outputs[i], inputs[j]);
  }
  return s;
}

}  // namespace ccs

#include "plant_models/pkm_kinematics.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

#include "plant_models/errors.h"
#include "support/near_trig.h"

namespace ccs {

namespace {

constexpr double kPsi[3] = {0.0, 2.0 * std::numbers::pi / 3.0, 4.0 * std::numbers::pi / 3.0};

// Below this radius (m) theta_i = atan2(C_iy, C_ix) is numerically meaningless.
constexpr double kRhoMin = 1e-9;

Eigen::Vector3d joint_offset(const Machine& m, int i) {  // c_i of Eq. 1
  return {m.r_pf * std::cos(kPsi[i]), m.r_pf * std::sin(kPsi[i]), m.l_tool};
}

const char* issue_text(PoseIssue issue) {
  switch (issue) {
    case PoseIssue::none:
      return "ok";
    case PoseIssue::not_finite:
      return "the pose holds NaN or inf";
    case PoseIssue::euler_singular:
      return "beta is too close to 0 or pi (ZYZ Euler singularity)";
    case PoseIssue::link_unreachable:
      return "the link cannot reach the spherical joint";
    case PoseIssue::on_base_axis:
      return "the spherical joint lies on the base axis";
  }
  return "?";
}

// IEEE remainder returns a itself when |a| <= pi (the nearest multiple of 2 pi is 0, and a tie at
// pi rounds to the even 0): the comparison gives the same bits and skips libm's call, which the
// forward kinematics' residual made three times per chord step.
double wrap_angle(double a) {
  return std::abs(a) <= std::numbers::pi ? a : std::remainder(a, 2.0 * std::numbers::pi);
}

}  // namespace

namespace {

// sin and cos of the ZYZ Euler angles, computed once per pose (R, H and the workspace test share
// them).
// The anchored trig (kNearAngle, sincos_near) is support/near_trig.h's.
struct EulerTrig {
  double ca, sa, cb, sb, cg, sg;
  EulerTrig(double alpha, double beta, double gamma)
      : ca(std::cos(alpha)),
        sa(std::sin(alpha)),
        cb(std::cos(beta)),
        sb(std::sin(beta)),
        cg(std::cos(gamma)),
        sg(std::sin(gamma)) {}
  // At eta from the trig (ca, sa, cb, sb, cg, sg) of eta_ref: each angle within kNearAngle of
  // its reference by the angle sum, the others by libm.
  EulerTrig(const std::array<double, 6>& ref, const Eigen::Vector3d& eta_ref,
            const Eigen::Vector3d& eta) {
    sincos_near(eta[0], AngleAnchor{eta_ref[0], ref[0], ref[1], true}, sa, ca);
    sincos_near(eta[1], AngleAnchor{eta_ref[1], ref[2], ref[3], true}, sb, cb);
    sincos_near(eta[2], AngleAnchor{eta_ref[2], ref[4], ref[5], true}, sg, cg);
  }
  std::array<double, 6> values() const { return {ca, sa, cb, sb, cg, sg}; }
};

// Whether x's Euler angles are within kNearAngle of the anchor's (KinematicsAnchor, the header).
bool angles_near(const KinematicsAnchor& near, const Vector6d& x) {
  return near.valid && (x.tail<3>() - near.eta).cwiseAbs().maxCoeff() <= kNearAngle;
}

Eigen::Matrix3d rotation_zyz(const EulerTrig& t) {
  Eigen::Matrix3d R;
  R << t.ca * t.cb * t.cg - t.sa * t.sg, -t.ca * t.cb * t.sg - t.sa * t.cg, t.ca * t.sb,  //
      t.sa * t.cb * t.cg + t.ca * t.sg, -t.sa * t.cb * t.sg + t.ca * t.cg, t.sa * t.sb,   //
      -t.sb * t.cg, t.sb * t.sg, t.cb;
  return R;
}

Eigen::Matrix3d euler_rate_matrix_zyz(const EulerTrig& t) {
  Eigen::Matrix3d H;             // Eq. 19
  H << 0.0, -t.sa, t.ca * t.sb,  //
      0.0, t.ca, t.sa * t.sb,    //
      1.0, 0.0, t.cb;
  return H;
}

}  // namespace

Eigen::Matrix3d rotation_zyz(double alpha, double beta, double gamma) {
  return rotation_zyz(EulerTrig(alpha, beta, gamma));
}

Eigen::Matrix3d euler_rate_matrix_zyz(double alpha, double beta) {
  return euler_rate_matrix_zyz(EulerTrig(alpha, beta, 0.0));
}

const char* to_string(SingularityStatus s) {
  switch (s) {
    case SingularityStatus::ok:
      return "ok";
    case SingularityStatus::near_singular:
      return "near_singular";
    case SingularityStatus::singular:
      return "singular";
  }
  return "?";
}

namespace {

// sin(beta_min), kept for the last beta_min seen on this thread: every pose level asks for it
// (two or three a servo tick), nearly always of the same machine, and a sin call cost about 1 %
// of a campaign draw's time (perf). The same bits as calling std::sin.
double sin_beta_min(double beta_min) noexcept {
  thread_local double last_beta = std::numeric_limits<double>::quiet_NaN();
  thread_local double last_sin = std::numeric_limits<double>::quiet_NaN();
  if (!(beta_min == last_beta)) {
    last_sin = std::sin(beta_min);
    last_beta = beta_min;
  }
  return last_sin;
}

// Shared by check_pose() and inverse_kinematics(): the workspace tests on precomputed R and C_i.
PoseCheck classify_pose(const Machine& machine, double sin_beta, const Eigen::Vector3d& rho) {
  PoseCheck out;
  out.reach_margin = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    const double margin = machine.l_link - std::abs(machine.r_base - rho[i]);
    if (margin < out.reach_margin) out.reach_margin = margin;
    if (out.ok() && !(margin > 0.0)) {
      out.issue = PoseIssue::link_unreachable;
      out.chain = i;
    } else if (out.ok() && rho[i] < kRhoMin) {
      out.issue = PoseIssue::on_base_axis;
      out.chain = i;
    }
  }
  if (out.ok() && std::abs(sin_beta) < sin_beta_min(machine.beta_min)) {
    out.issue = PoseIssue::euler_singular;
  }
  return out;
}

// The spherical joints at the finite pose x: R (from trig), s_i = R c_i, C_i = p + s_i, rho_i =
// |C_i,xy|, and the workspace check on them. One computation for check_pose(),
// inverse_kinematics() and the forward kinematics' joints at its guess, so that all three see
// the same bits.
PoseCheck chain_centres(const Machine& machine, const Vector6d& x, const EulerTrig& trig,
                        Eigen::Matrix3d& R, std::array<Eigen::Vector3d, 3>& s,
                        std::array<Eigen::Vector3d, 3>& C, Eigen::Vector3d& rho) {
  R = rotation_zyz(trig);
  for (int i = 0; i < 3; ++i) {
    s[i] = R * joint_offset(machine, i);
    C[i] = x.head<3>() + s[i];
    // |C_i,xy|; coordinates are O(0.1 m), so hypot's overflow protection is not needed.
    rho[i] = std::sqrt(C[i].x() * C[i].x() + C[i].y() * C[i].y());
  }
  return classify_pose(machine, trig.sb, rho);
}

// Whether the workspace test at these values could decide otherwise with libm's trig: the
// anchor's trig is libm's to an ulp or so, C_i and rho_i to about eps |s_i|, so within 1e-12
// (relative; far above that) of a boundary the pose level is recomputed with libm, and it fails
// exactly where check_pose() does.
bool near_workspace_boundary(const Machine& machine, double sin_beta, const Eigen::Vector3d& rho) {
  constexpr double kAmbiguous = 1e-12;
  if (std::abs(std::abs(sin_beta) - sin_beta_min(machine.beta_min)) <= kAmbiguous) return true;
  const double scale = machine.r_base + machine.l_link;
  for (int i = 0; i < 3; ++i) {
    const double reach = machine.l_link - std::abs(machine.r_base - rho[i]);
    if (std::abs(reach) <= kAmbiguous * scale || std::abs(rho[i] - kRhoMin) <= kAmbiguous * scale)
      return true;
  }
  return false;
}

// theta_i = atan2(C_y, C_x) from the nearby pose's theta_i: plus the angle from (cx, cy) to
// (C_x, C_y), atan(z) with z = cross / dot by its series where |z| <= kNearAngle (the first term
// left out, z^7 / 7, below 1e-18 relative), else atan2. theta's error is about eps absolute
// (atan2's is relative, which only differs for theta near 0; the joint angle's users need it
// absolute). The reference's theta is atan2's, so the error does not add up over pose levels.
// `was_near`, if given, is cleared where atan2 was needed.
double near_theta(const KinematicsAnchor& near, int i, const Eigen::Vector3d& C,
                  bool* was_near = nullptr) {
  const auto ii = static_cast<std::size_t>(i);
  const double cross = near.cx[ii] * C.y() - near.cy[ii] * C.x();
  const double dot = near.cx[ii] * C.x() + near.cy[ii] * C.y();
  if (dot > 0.0 && std::abs(cross) <= kNearAngle * dot) {
    const double z = cross / dot, z2 = z * z;
    const double theta = near.theta[ii] + z * (1.0 + z2 * (-1.0 / 3.0 + z2 * (1.0 / 5.0)));
    // Across the branch cut at +-pi, atan2's range (-pi, pi] decides.
    if (std::abs(theta) < 3.0) return theta;
  }
  if (was_near) *was_near = false;
  return std::atan2(C.y(), C.x());
}

// Eq. 2 for chain i from C_i and rho_i: theta_i, d_i and the passive angle's cosine and sine.
struct ChainJoints {
  double theta, d, cphi, sphi;
};
ChainJoints chain_joints(const Machine& machine, const Eigen::Vector3d& C, double rho,
                         const KinematicsAnchor* near = nullptr, int i = 0,
                         bool* was_near = nullptr) {
  ChainJoints j;
  j.theta = near ? near_theta(*near, i, C, was_near) : std::atan2(C.y(), C.x());  // Eq. 2
  j.cphi = (machine.r_base - rho) / machine.l_link;
  // sin(phi) > 0 without a second transcendental call; (1 - c)(1 + c) is accurate for all c.
  j.sphi = std::sqrt((1.0 - j.cphi) * (1.0 + j.cphi));
  j.d = C.z() - machine.l_link * j.sphi;  // Eq. 2
  return j;
}

}  // namespace

PoseCheck check_pose(const Machine& machine, const Vector6d& x) {
  if (!x.allFinite()) {
    PoseCheck out;
    out.issue = PoseIssue::not_finite;
    return out;
  }
  Eigen::Matrix3d R;
  std::array<Eigen::Vector3d, 3> s, C;
  Eigen::Vector3d rho;
  return chain_centres(machine, x, EulerTrig(x[3], x[4], x[5]), R, s, C, rho);
}

// The pose level of inverse_kinematics() without its throw: the workspace check of x, and if it
// passes k filled as inverse_kinematics() fills it (else k is partly written). With `near`, the
// Euler angles' trig and theta_i from that pose (KinematicsAnchor): the same to an ulp.
static PoseCheck pose_level(const Machine& machine, const Vector6d& x, PkmKinematics& k,
                            const KinematicsAnchor* near = nullptr, bool* was_near = nullptr);

void inverse_kinematics(const Machine& machine, const Vector6d& x, PkmKinematics& k) {
  const PoseCheck check = pose_level(machine, x, k);
  if (!check.ok()) {
    throw InputError(fmt::format(
        "pose [{:.6g}, {:.6g}, {:.6g} m, {:.6g}, {:.6g}, {:.6g} rad] is outside the workspace: "
        "{}{} "
        "(reach margin l_link - |r_b - rho_i| = {:.6g} m; |sin beta| must be >= sin({:.4g} rad))",
        x[0], x[1], x[2], x[3], x[4], x[5], issue_text(check.issue),
        check.chain >= 0 ? fmt::format(" (chain {})", check.chain + 1) : std::string(),
        check.reach_margin, machine.beta_min));
  }
}

// x as the anchor, from libm's trig at x and the joints' C_i and q computed from it.
static void set_anchor(const Vector6d& x, const EulerTrig& trig,
                       const std::array<Eigen::Vector3d, 3>& C, const Vector6d& q,
                       KinematicsAnchor& anchor) {
  anchor.eta = x.tail<3>();
  anchor.trig = trig.values();
  for (std::size_t i = 0; i < 3; ++i) {
    anchor.cx[i] = C[i].x();
    anchor.cy[i] = C[i].y();
    anchor.theta[i] = q[static_cast<Eigen::Index>(i)];
  }
  anchor.valid = true;
}

void inverse_kinematics(const Machine& machine, const Vector6d& x, PkmKinematics& k,
                        KinematicsAnchor& anchor) {
  if (x.allFinite() && angles_near(anchor, x)) {
    bool near = true;
    if (pose_level(machine, x, k, &anchor, &near).ok() && near) return;
  }
  inverse_kinematics(machine, x, k);  // libm, and its checks and messages
  // The trig again: the same libm calls as pose_level()'s, the same bits.
  set_anchor(x, EulerTrig(x[3], x[4], x[5]), k.C, k.q_a, anchor);
}

// q_a at x alone, through the same chain_centres() and chain_joints() as pose_level() (so the
// same bits), for the forward kinematics' residual at its guess; false, q unset, when x is
// outside the workspace. With `anchor`: from the anchor where x's angles and joint angles are
// within kNearAngle of its (KinematicsAnchor), else by libm, and x becomes the anchor.
static bool joint_positions(const Machine& machine, const Vector6d& x, Vector6d& q,
                            KinematicsAnchor* anchor = nullptr) {
  if (!x.allFinite()) return false;
  Eigen::Matrix3d R;
  std::array<Eigen::Vector3d, 3> s, C;
  Eigen::Vector3d rho;
  if (anchor && angles_near(*anchor, x)) {
    const EulerTrig trig(anchor->trig, anchor->eta, x.tail<3>());
    const bool ok = chain_centres(machine, x, trig, R, s, C, rho).ok();
    bool near = !near_workspace_boundary(machine, trig.sb, rho);
    if (near && !ok) return false;
    for (int i = 0; i < 3 && near; ++i) {
      const ChainJoints j = chain_joints(machine, C[i], rho[i], anchor, i, &near);
      q[i] = j.theta;
      q[3 + i] = j.d;
    }
    if (near) return true;  // else a joint angle moved too far or x is at a workspace boundary
  }
  const EulerTrig trig(x[3], x[4], x[5]);
  if (!chain_centres(machine, x, trig, R, s, C, rho).ok()) return false;
  for (int i = 0; i < 3; ++i) {
    const ChainJoints j = chain_joints(machine, C[i], rho[i]);
    q[i] = j.theta;
    q[3 + i] = j.d;
  }
  if (anchor) set_anchor(x, trig, C, q, *anchor);
  return true;
}

static PoseCheck pose_level(const Machine& machine, const Vector6d& x, PkmKinematics& k,
                            const KinematicsAnchor* near, bool* was_near) {
  if (near && !near->valid) near = nullptr;
  PoseCheck check;
  if (!x.allFinite()) {
    check.issue = PoseIssue::not_finite;
  } else {
    const EulerTrig trig =
        near ? EulerTrig(near->trig, near->eta, x.tail<3>()) : EulerTrig(x[3], x[4], x[5]);
    check = chain_centres(machine, x, trig, k.R, k.s, k.C, k.rho);
    if (near && near_workspace_boundary(machine, trig.sb, k.rho)) {
      if (was_near) *was_near = false;
      return pose_level(machine, x, k);
    }
    k.H = euler_rate_matrix_zyz(trig);
    k.sin_beta = trig.sb;
  }
  if (!check.ok()) return check;
  k.x = x;
  k.axis = k.R.col(2);
  k.reach_margin = check.reach_margin;
  const double l = machine.l_link;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d& s = k.s[i];
    const Eigen::Vector3d& C = k.C[i];
    const double rho = k.rho[i];
    const auto [theta, d, cphi, sphi] = chain_joints(machine, C, rho, near, i, was_near);
    k.u[i] = Eigen::Vector3d(C.x() / rho, C.y() / rho, 0.0);
    k.e[i] = Eigen::Vector3d(-C.y() / rho, C.x() / rho, 0.0);
    k.B[i] = Eigen::Vector3d(machine.r_base * k.u[i].x(), machine.r_base * k.u[i].y(), d);
    k.rho[i] = rho;
    k.cos_phi[i] = cphi;
    k.sin_phi[i] = sphi;
    k.q_a[i] = theta;
    k.q_a[3 + i] = d;

    // dC_i/dx = [I, -[s]x H]: dC = dp + omega x s with omega = H d(eta).
    Matrix36d& G = k.G[i];
    G.leftCols<3>().setIdentity();
    for (int j = 0; j < 3; ++j) G.col(3 + j) = k.H.col(j).cross(s);
    // Differentiating Eq. 2: d theta = e.dC / rho, d rho = u.dC, d phi = d rho / (l sin phi),
    // d d = dC_z - l cos phi d phi. With u = (cu, su, 0) and e = (-su, cu, 0), u^T G and e^T G
    // are [u^T, u^T B] and [e^T, e^T B] (B = G's right block), written out.
    const double cu = k.u[i].x(), su = k.u[i].y();
    const double inv_rho = 1.0 / rho, inv_ls = 1.0 / (l * sphi), a = cphi / sphi;
    Eigen::Matrix<double, 1, 6> a_rho, a_theta;
    a_rho << cu, su, 0.0, 0.0, 0.0, 0.0;
    a_theta << -su, cu, 0.0, 0.0, 0.0, 0.0;
    for (int j = 3; j < 6; ++j) {
      a_rho[j] = cu * G(0, j) + su * G(1, j);
      a_theta[j] = cu * G(1, j) - su * G(0, j);
    }
    k.Jinv.row(i) = inv_rho * a_theta;
    k.Jphi.row(i) = inv_ls * a_rho;
    k.Jinv.row(3 + i) = G.row(2) - a * a_rho;
  }
  return check;
}

namespace {

// Gram matrix A^T A: the 21 column dot products of the upper triangle, mirrored (half the work of
// the general product, and exactly symmetric).
Matrix6d gram(const Matrix6d& A) {
  Matrix6d B;
  for (int j = 0; j < 6; ++j) {
    for (int i = 0; i <= j; ++i) B(i, j) = B(j, i) = A.col(i).dot(A.col(j));
  }
  return B;
}

// Largest eigenvalue of a symmetric positive semidefinite B: 4 squarings give P ~ B^16, then 4
// power steps with P give v ~ B^80 e_j; the Rayleigh quotient of v is a lower bound of lambda_max
// with relative error (1 - r) r^160 <= 1 / (161 e) < 2.3e-3 for any ratio r = lambda_2/lambda_1
// (at rounding level unless r is within a few % of 1). Several times cheaper than an eigen-solver,
// which would not fit the 2 us budget of one evaluation.
double lambda_max_psd(const Matrix6d& B) {
  const double tr = B.trace();
  if (!(tr > 0.0) || !std::isfinite(tr)) return 0.0;
  // One normalization suffices: with trace(P) = 1, |P_ij| <= 1 and lambda_max(P) >= 1/6, so the
  // powers below neither overflow nor lose their dominant part (lambda_max(P^16) >= 6^-16), and
  // the Rayleigh quotient does not depend on the scale of v. (Normalizing every step would put a
  // division on the critical path of this latency-bound chain.)
  Matrix6d P = B * (1.0 / tr);
  for (int k = 0; k < 4; ++k) P = gram(P);  // P^2 = P^T P, P symmetric
  Eigen::Index j = 0;
  P.diagonal().maxCoeff(&j);
  Vector6d v = P.col(j);
  for (int k = 0; k < 4; ++k) {
    const Vector6d w = P * v;
    v = w;
  }
  const double vv = v.squaredNorm();
  if (!(vv > 0.0) || !std::isfinite(vv)) return 0.0;
  return v.dot(B * v) / vv;
}

Matrix6d scaled_inverse_jacobian(const Machine& machine, const Matrix6d& Jinv) {
  Matrix6d A = Jinv;
  A.topRows<3>() *= machine.r_base;
  A.rightCols<3>() /= machine.r_pf;
  return A;
}

// Step k of gauss_jordan_inverse, in place on the row-major 6 x 6 W: pivot, swap, scale and
// eliminate. W's column k, which no later step reads as A's, then holds the inverse's column for
// the unit that pivot row k carried (unit[k]; col[k] remembers which), and every other column
// gets its row operations: A's to the right of k, the inverse's filled so far to the left. A
// template, so that every row operation has a length known at compile time. False for an exactly
// zero pivot.
template <int k>
bool gauss_jordan_step(double (&W)[6][6], int (&unit)[6], int (&col)[6], double& det) {
  int p = k;
  double biggest = std::abs(W[k][k]);
  for (int i = k + 1; i < 6; ++i) {
    if (std::abs(W[i][k]) > biggest) {
      biggest = std::abs(W[i][k]);
      p = i;
    }
  }
  if (p != k) {
    for (int j = 0; j < 6; ++j) std::swap(W[k][j], W[p][j]);
    std::swap(unit[k], unit[p]);
    det = -det;
  }
  const double pivot = W[k][k];
  det *= pivot;
  if (pivot == 0.0) return false;
  const double r = 1.0 / pivot;
  col[k] = unit[k];
  // Whole rows, column k included and then overwritten: the rows' operations are then whole
  // 6-vectors (the compiler pairs them into SSE2 operations), each element computed as before.
  for (int j = 0; j < 6; ++j) W[k][j] *= r;
  W[k][k] = r;  // the unit's 1 times r
  for (int i = 0; i < 6; ++i) {
    if (i == k) continue;
    const double m = W[i][k];
    for (int j = 0; j < 6; ++j) W[i][j] -= m * W[k][j];
    W[i][k] = 0.0 - m * r;  // the unit column's 0 - m r, as on [A | I]
  }
  return true;
}

// A^-1 and det A by Gauss-Jordan elimination with partial pivoting (row-major, so every step is
// whole-row operations of fixed length), the same pivots as the LU with partial pivoting and as
// accurate for the inverse (Higham, Accuracy and Stability of Numerical Algorithms, Sec. 14.4).
// Written out because Eigen's PartialPivLU::inverse() of a fixed 6x6 runs through its
// dynamic-size blocked triangular solvers (about 2.5x the time). In place: on [A | I] a step's
// row operations on the identity's columns whose unit is in a row not yet pivoted change nothing
// (the pivot row has 0 there), so each step does 6 columns' operations instead of 12 - k - 1:
// every nonzero of the inverse and det are computed by the same operations as on [A | I], to the
// bit; only the sign of some exact zeros can differ (2e6 random, badly scaled, singular and
// sparse matrices against the [A | I] version, 2026-12-24), and NaN payloads as before. About
// 30 % less time (213 against 305 ns a call, -O2). Returns det A; when it is 0 (an exactly zero
// pivot), inv is not computed.
double gauss_jordan_inverse(const Matrix6d& A, Matrix6d& inv) {
  double W[6][6];
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) W[i][j] = A(i, j);
  int unit[6] = {0, 1, 2, 3, 4, 5}, col[6];
  double det = 1.0;
  if (!gauss_jordan_step<0>(W, unit, col, det) || !gauss_jordan_step<1>(W, unit, col, det) ||
      !gauss_jordan_step<2>(W, unit, col, det) || !gauss_jordan_step<3>(W, unit, col, det) ||
      !gauss_jordan_step<4>(W, unit, col, det) || !gauss_jordan_step<5>(W, unit, col, det))
    return 0.0;
  for (int k = 0; k < 6; ++k)
    for (int i = 0; i < 6; ++i) inv(i, col[k]) = W[i][k];
  return det;
}

// J = S_x^-1 Js S_q from the inverse Js of the dimensionless J^-1 (scaled_inverse_jacobian).
Matrix6d unscaled_jacobian(const Machine& machine, Matrix6d Js) {
  Js.bottomRows<3>() /= machine.r_pf;
  Js.leftCols<3>() *= machine.r_base;
  return Js;
}

}  // namespace

namespace {

// The status "ok" without the estimates, from the squared Frobenius norms tr_A of A = S_q J^-1
// S_x^-1 and tr_J of its inverse Js (finite, det A != 0): true (k's sigma_min, sigma_max and cond
// NaN, its status ok) where the tests below decide. The estimates lambda of lambda_max_psd are
// Rayleigh quotients, so lambda <= lambda_max <= trace of each Gram matrix = the squared
// Frobenius norm; kMargin covers the rounding of the traces, of the quotients and of
// 1 / sqrt(lambda). Then the estimate sigma_min = 1 / sqrt(lambda_J) >= 1 / sqrt(tr_J) and
// sigma_max = sqrt(lambda_A) <= sqrt(tr_A), and the tests, where they hold, give the status the
// estimates would: ok. The caller sets k.J.
bool ok_by_norms(const Machine& machine, double tr_A, double tr_J, PkmKinematics& k) {
  constexpr double kMargin = 1.0 + 1e-10;
  tr_A *= kMargin;
  tr_J *= kMargin;
  const double warn = machine.singular_sigma_warn;
  const double lost = 1e3 * std::numeric_limits<double>::epsilon();
  if (!(tr_J * warn * warn < 1.0 && tr_J * tr_A * lost * lost < 1.0)) return false;
  k.sigma_min = k.sigma_max = k.cond = std::numeric_limits<double>::quiet_NaN();
  k.status = SingularityStatus::ok;
  return true;
}

// The conditioning and the status from A = S_q J^-1 S_x^-1, its inverse Js and det A (Js and
// det from gauss_jordan_inverse(A)).
void finish_conditioning(const Machine& machine, const Matrix6d& A, Matrix6d Js, double det,
                         PkmKinematics& k, ConditioningDetail detail) {
  k.det_Jinv_scaled = det;
  if (k.det_Jinv_scaled == 0.0) Js.setConstant(std::numeric_limits<double>::quiet_NaN());
  if (detail == ConditioningDetail::status && k.det_Jinv_scaled != 0.0 && Js.allFinite() &&
      ok_by_norms(machine, A.squaredNorm(), Js.squaredNorm(), k)) {
    k.J = unscaled_jacobian(machine, Js);
    return;
  }
  const double lam_A = lambda_max_psd(gram(A));
  const double lam_J = Js.allFinite() ? lambda_max_psd(gram(Js)) : 0.0;
  k.sigma_max = std::sqrt(lam_A);
  k.sigma_min = lam_J > 0.0 ? 1.0 / std::sqrt(lam_J) : 0.0;
  // 1e3 eps relative to sigma_max: below it the inverse has lost all digits.
  if (!(k.det_Jinv_scaled != 0.0) || !Js.allFinite() ||
      !(k.sigma_min > 1e3 * std::numeric_limits<double>::epsilon() * k.sigma_max)) {
    k.status = SingularityStatus::singular;
    k.cond = std::numeric_limits<double>::infinity();
    k.J.setConstant(std::numeric_limits<double>::quiet_NaN());
    return;
  }
  k.cond = k.sigma_max / k.sigma_min;
  k.J = unscaled_jacobian(machine, Js);
  k.status = k.sigma_min < machine.singular_sigma_warn ? SingularityStatus::near_singular
                                                       : SingularityStatus::ok;
}

}  // namespace

void jacobian_and_conditioning(const Machine& machine, PkmKinematics& k,
                               ConditioningDetail detail) {
  const Matrix6d A = scaled_inverse_jacobian(machine, k.Jinv);
  Matrix6d Js;  // = S_x J S_q^-1 = A^-1
  const double det = gauss_jordan_inverse(A, Js);
  finish_conditioning(machine, A, Js, det, k, detail);
}

void conditioning_from_chord(const Machine& machine, const FkChord& chord, PkmKinematics& k,
                             ConditioningDetail detail) {
  // The status from the norms refresh_chord() took of the same A and Js, and J as it made it:
  // the same bits as finish_conditioning() below, without A, its norm or a copy of Js.
  // chord.valid is the precondition; checked anyway, since an invalid chord's norms are those of
  // an earlier pose (or 0), which would pass the test (the old path gives "singular" there).
  if (detail == ConditioningDetail::status && chord.valid &&
      ok_by_norms(machine, chord.Jinv_scaled_norm2, chord.J_scaled_norm2, k)) {
    k.det_Jinv_scaled = chord.det_Jinv_scaled;
    k.J = chord.J;
    return;
  }
  finish_conditioning(machine, scaled_inverse_jacobian(machine, k.Jinv), chord.J_scaled,
                      chord.det_Jinv_scaled, k, detail);
}

Conditioning exact_conditioning(const Machine& machine, const PkmKinematics& k) {
  Conditioning out;
  out.singular_values_raw = Eigen::JacobiSVD<Matrix6d>(k.Jinv).singularValues();
  out.singular_values =
      Eigen::JacobiSVD<Matrix6d>(scaled_inverse_jacobian(machine, k.Jinv)).singularValues();
  const double inf = std::numeric_limits<double>::infinity();
  out.cond_raw = out.singular_values_raw[5] > 0.0
                     ? out.singular_values_raw[0] / out.singular_values_raw[5]
                     : inf;
  out.cond = out.singular_values[5] > 0.0 ? out.singular_values[0] / out.singular_values[5] : inf;
  return out;
}

void kinematic_rates(const Machine& machine, const Vector6d& xdot, PkmKinematics& k) {
  k.xdot = xdot;
  const Eigen::Vector3d eta_dot = xdot.tail<3>();
  const Eigen::Vector3d pdot = xdot.head<3>();
  k.omega = k.H * eta_dot;
  // omega = alpha_dot z + beta_dot y1 + gamma_dot a with y1_dot = alpha_dot z x y1 and
  // a_dot = omega x a, so at eta_ddot = 0: omega_dot = alpha_dot beta_dot z x y1 + gamma_dot omega
  // x a.
  const Eigen::Vector3d y1 = k.H.col(1);
  k.omegadot_bias = eta_dot[0] * eta_dot[1] * Eigen::Vector3d::UnitZ().cross(y1) +
                    eta_dot[2] * k.omega.cross(k.axis);
  k.qdot_a.noalias() = k.Jinv * xdot;
  k.phidot.noalias() = k.Jphi * xdot;
  const double l = machine.l_link;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d& s = k.s[i];
    const Eigen::Vector3d ws = k.omega.cross(s);
    k.Cdot[i] = pdot + ws;
    const Eigen::Vector3d a = k.omegadot_bias.cross(s) + k.omega.cross(ws);
    k.Cddot_bias[i] = a;
    const double rho = k.rho[i];
    const double thetadot = k.qdot_a[i];
    const double rhodot = k.u[i].dot(k.Cdot[i]);
    k.rhodot[i] = rhodot;
    // Polar coordinates: radial a_r = rho_dd - rho theta_d^2, tangential a_t = rho theta_dd +
    // 2 rho_d theta_d.
    const double rhoddot = k.u[i].dot(a) + rho * thetadot * thetadot;
    const double thetaddot = (k.e[i].dot(a) - 2.0 * rhodot * thetadot) / rho;
    const double cphi = k.cos_phi[i], sphi = k.sin_phi[i];
    const double phidot = k.phidot[i];
    // cos phi = (r_b - rho)/l twice differentiated; d = C_z - l sin phi twice differentiated.
    const double phiddot = (rhoddot / l - cphi * phidot * phidot) / sphi;
    const double dddot = a.z() - l * (cphi * phiddot - sphi * phidot * phidot);
    k.qddot_bias[i] = thetaddot;
    k.qddot_bias[3 + i] = dddot;
    k.phiddot_bias[i] = phiddot;
  }
}

FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a, const Vector6d& x_guess,
                            const FkOptions& options) {
  PkmKinematics k;
  return forward_kinematics(machine, q_a, x_guess, options, k);
}

// The iteration of both forward_kinematics() overloads; chord may be null (no warm start).
static FkResult forward_kinematics_from(const Machine& machine, const Vector6d& q_a,
                                        const Vector6d& x_guess, const FkOptions& options,
                                        PkmKinematics& k, FkChord* chord,
                                        const Vector6d* x_fallback = nullptr);

FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a, const Vector6d& x_guess,
                            const FkOptions& options, PkmKinematics& k) {
  return forward_kinematics_from(machine, q_a, x_guess, options, k, nullptr);
}

FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a, const Vector6d& x_guess,
                            const FkOptions& options, PkmKinematics& k, FkChord& chord) {
  return forward_kinematics_from(machine, q_a, x_guess, options, k, &chord);
}

FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a, const Vector6d& x_guess,
                            const Vector6d& x_fallback, const FkOptions& options, PkmKinematics& k,
                            FkChord& chord) {
  return forward_kinematics_from(machine, q_a, x_guess, options, k, &chord, &x_fallback);
}

namespace {

// J = (J^-1)^-1 at k's pose, through the dimensionless J^-1 as jacobian_and_conditioning
// computes it (a 6 x 6 Gauss-Jordan inverse); false (chord invalid) if that is exactly singular
// or not finite.
bool refresh_chord(const Machine& machine, const PkmKinematics& k, FkChord& chord) {
  Matrix6d& Js = chord.J_scaled;  // = S_x J S_q^-1
  const Matrix6d A = scaled_inverse_jacobian(machine, k.Jinv);
  const double det = gauss_jordan_inverse(A, Js);
  chord.det_Jinv_scaled = det;
  chord.valid = det != 0.0 && std::isfinite(det) && Js.allFinite();
  if (!chord.valid) return false;
  chord.J = unscaled_jacobian(machine, Js);
  chord.Jinv_scaled_norm2 = A.squaredNorm();
  chord.J_scaled_norm2 = Js.squaredNorm();
  return true;
}

}  // namespace

static FkResult forward_kinematics_from(const Machine& machine, const Vector6d& q_a,
                                        const Vector6d& x_guess_in, const FkOptions& options,
                                        PkmKinematics& k, FkChord* chord,
                                        const Vector6d* x_fallback) {
  if (!q_a.allFinite()) throw InputError("forward_kinematics: q_a holds NaN or inf");
  auto residual_of = [&](const Vector6d& q) {
    Vector6d r = q - q_a;
    for (int i = 0; i < 3; ++i) r[i] = wrap_angle(r[i]);
    return r;
  };
  auto residual = [&](const PkmKinematics& kk) { return residual_of(kk.q_a); };
  // With a chord the guess needs only its joints (the residual for the first chord step); k
  // gets the full pose level there only if the chord steps give up before moving.
  const bool try_chord = chord != nullptr && chord->valid;
  // The pose whose trig and joint angles the guess's joints and the chord steps' pose levels
  // start from (KinematicsAnchor): the chord's anchor, kept from call to call.
  KinematicsAnchor* anchor = try_chord ? &chord->anchor : nullptr;
  Vector6d q_guess;
  bool k_at_x = false;
  // The iteration starts at the first of x_guess and x_fallback inside the workspace; the
  // workspace check is the one its joints need anyway (joint_positions() and pose_level() fail
  // exactly where check_pose() does). With a chord the start needs its joints only, without
  // one its whole pose level (in k).
  const auto start_at = [&](const Vector6d& g) {
    if (try_chord) return joint_positions(machine, g, q_guess, anchor);
    if (!pose_level(machine, g, k).ok()) return false;
    q_guess = k.q_a;
    k_at_x = true;
    return true;
  };
  const Vector6d* guess = &x_guess_in;
  bool started = start_at(*guess);
  if (!started && x_fallback) started = start_at(*(guess = x_fallback));
  const Vector6d& x_guess = *guess;
  if (!started) inverse_kinematics(machine, x_guess, k);  // outside: throws the InputError
  auto merit = [&](const Vector6d& res) {
    return (machine.r_base * res.head<3>()).squaredNorm() + res.tail<3>().squaredNorm();
  };
  Vector6d r = residual_of(q_guess);
  const auto converged = [&](const Vector6d& res) {
    return res.head<3>().cwiseAbs().maxCoeff() <= options.tol_angle &&
           res.tail<3>().cwiseAbs().maxCoeff() <= options.tol_length;
  };
  const auto step_within = [&](const Vector6d& step) {
    return step.head<3>().cwiseAbs().maxCoeff() <= options.tol_length &&
           step.tail<3>().cwiseAbs().maxCoeff() <= options.tol_angle;
  };
  FkResult out;
  Vector6d x = x_guess;
  // The converged answer: the pose x, its residual r, and the chord refreshed there.
  const auto answer = [&] {
    out.x = x;
    out.residual_angle = r.head<3>().cwiseAbs().maxCoeff();
    out.residual_length = r.tail<3>().cwiseAbs().maxCoeff();
    if (chord) refresh_chord(machine, k, *chord);
    return out;
  };
  if (try_chord) {
    constexpr int kChordSteps = 4;
    for (int it = 1; it <= kChordSteps; ++it) {
      const Vector6d step = -(chord->J * r);
      if (!step.allFinite()) break;
      const Vector6d trial = x + step;
      // Evaluated in k itself (no copy of an accepted trial, the usual case); a rejected trial
      // leaves k to be recomputed at x below.
      k_at_x = false;
      if (!pose_level(machine, trial, k, anchor).ok()) break;  // left the workspace
      const Vector6d r_trial = residual(k);
      const bool done = converged(r_trial);
      if (!(merit(r_trial) <= 1e-2 * merit(r)) && !done) break;  // < tenfold: Newton goes on
      x = trial;
      k_at_x = true;
      r = r_trial;
      out.iterations = it;
      if (done && step_within(step)) return answer();
      // The next chord step within half the tolerances: it estimates this pose's own error
      // (with a tenfold contraction the distance to the solution is at most 1.11 times it, so
      // 0.56 times the tolerances, to first order), and the loop would take it and stop. Where the
      // guess was off by more than the tolerances but by little (the encoder noise's second order,
      // ~1e-10 m), that saves a second step and its inverse kinematics per reading. Half, not a
      // tenth: at some poses the residual's rounding alone makes J r ~1.4e-13 rad (the
      // conditioning times eps), which a second step would not improve on.
      if (done && step_within(2.0 * (chord->J * r))) return answer();
    }
    if (!k_at_x) inverse_kinematics(machine, x, k);  // Newton needs J^-1 at x
  }
  double last_step_len = 0.0, last_step_ang = 0.0;
  const int chord_steps = out.iterations;  // Newton's own budget is max_iterations
  for (int it = chord_steps + 1; it <= chord_steps + options.max_iterations; ++it) {
    const Eigen::PartialPivLU<Matrix6d> lu(k.Jinv);
    const double rcond_proxy = std::abs(lu.determinant());
    if (!(rcond_proxy > 0.0) || !std::isfinite(rcond_proxy)) {
      throw NumericalError(fmt::format(
          "forward_kinematics: J^-1 is singular at iteration {} (parallel singularity); no pose "
          "returned",
          it));
    }
    const Vector6d step = -lu.solve(r);
    if (!step.allFinite()) {
      throw NumericalError(
          fmt::format("forward_kinematics: non-finite Newton step at iteration {}", it));
    }
    // Damped Newton: halve steps that leave the workspace or do not reduce the residual, measured
    // in consistent units (carriage arc length r_b theta and d, m). Near the base axis (small
    // rho_i) theta_i is strongly nonlinear and a full step from a fair guess can overshoot.
    const double merit0 = merit(r);
    double t = 1.0;
    bool moved = false;
    Vector6d r_trial;
    PkmKinematics k_trial;
    for (int halving = 0; halving < 30; ++halving, t *= 0.5) {
      const Vector6d trial = x + t * step;
      if (!pose_level(machine, trial, k_trial).ok()) continue;
      r_trial = residual(k_trial);
      if (merit(r_trial) < merit0 || converged(r_trial) || halving == 29) {
        x = trial;
        moved = true;
        break;
      }
    }
    if (!moved) {
      throw NumericalError(fmt::format(
          "forward_kinematics: every Newton step at iteration {} leaves the workspace", it));
    }
    k = k_trial;
    r = r_trial;
    out.iterations = it;
    last_step_len = (t * step).head<3>().cwiseAbs().maxCoeff();
    last_step_ang = (t * step).tail<3>().cwiseAbs().maxCoeff();
    if (t == 1.0 && step_within(t * step) && converged(r)) return answer();
  }
  jacobian_and_conditioning(machine, k);
  throw NumericalError(fmt::format(
      "forward_kinematics: no convergence in {} Newton iterations (joint residual {:.3g} rad, "
      "{:.3g} m; last step {:.3g} m, {:.3g} rad; tolerances {:.3g} rad, {:.3g} m; sigma_min of the "
      "dimensionless J^-1 = {:.3g}{}); no pose returned",
      options.max_iterations, r.head<3>().cwiseAbs().maxCoeff(), r.tail<3>().cwiseAbs().maxCoeff(),
      last_step_len, last_step_ang, options.tol_angle, options.tol_length, k.sigma_min,
      k.status == SingularityStatus::ok
          ? ""
          : ": near a parallel singularity q_a does not determine the pose to the tolerance"));
}

}  // namespace ccs

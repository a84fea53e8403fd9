// Kinematics of the 3-PPRS machine: IK at a hand-computed pose, analytic J^-1 against central
// differences, FK(IK(x)) = x, workspace errors and the parallel singularity on the paper's
// hemisphere path.
#include <catch2/catch.hpp>

#include <Eigen/SVD>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <numbers>
#include <random>

#include "plant_models/errors.h"
#include "plant_models/pkm_kinematics.h"

using namespace ccs;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

// Eqs. 56-57 at inclination sigma and azimuth omega.
Vector6d hemisphere_pose(double sigma, double omega) {
  const double R = 0.030;
  Vector6d x;
  x << R * std::cos(sigma) * std::cos(omega), R * std::cos(sigma) * std::sin(omega),
      -0.08 + R * std::sin(sigma), omega, -sigma + kPi / 2, 0.0;
  return x;
}

Vector6d hemisphere_at_time(double t) {
  const double sigma = kPi / 4 + kPi / 18 * std::sin(1.5 * kPi * t);
  return hemisphere_pose(sigma, 0.1 * kPi * t);
}

Vector6d ik(const Machine& m, const Vector6d& x) {
  PkmKinematics k;
  inverse_kinematics(m, x, k);
  return k.q_a;
}

// Uniform draws from a seeded generator, for the tests at random poses.
class Uniform {
 public:
  explicit Uniform(std::uint64_t seed) : rng_(seed) {}
  double operator()(double lo, double hi) { return lo + (hi - lo) * u_(rng_); }

 private:
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> u_{0.0, 1.0};
};

// A pose from the box the random tests draw: p in [-0.02, 0.02]^2 x [-0.08, -0.05] m, alpha in
// [-3, 3] rad, beta in [beta_lo, 60 deg], gamma in [-0.5, 0.5] rad (not all in the workspace).
Vector6d random_box_pose(Uniform& pick, double beta_lo) {
  Vector6d x;
  x << pick(-0.02, 0.02), pick(-0.02, 0.02), pick(-0.08, -0.05), pick(-3.0, 3.0),
      pick(beta_lo, 60 * kDeg), pick(-0.5, 0.5);
  return x;
}

}  // namespace

TEST_CASE("IK matches a hand-computed pose (tool horizontal, beta = 90 deg)") {
  const Machine m;
  Vector6d x;
  x << 0.0, 0.0, -0.08, 0.0, kPi / 2, 0.0;
  PkmKinematics k;
  inverse_kinematics(m, x, k);
  // R = Ry(90 deg) maps (a, b, c) to (c, b, -a): C_1 = (0.01, 0, -0.09),
  // C_2,3 = (0.01, +-0.005 sqrt(3), -0.075).
  CHECK(k.C[0].isApprox(Eigen::Vector3d(0.01, 0.0, -0.09), 1e-14));
  CHECK(k.C[1].isApprox(Eigen::Vector3d(0.01, 0.005 * std::sqrt(3.0), -0.075), 1e-14));
  // Chain 1: rho = 0.01, cos phi = (0.125 - 0.01)/0.15 = 23/30, sin phi = sqrt(371)/30.
  CHECK(k.q_a[0] == Approx(0.0).margin(1e-15));
  CHECK(k.phi()[0] == Approx(std::acos(23.0 / 30.0)).epsilon(1e-14));
  CHECK(k.q_a[3] == Approx(-0.09 - 0.005 * std::sqrt(371.0)).epsilon(1e-14));
  // Chains 2, 3: theta = +-atan(sqrt(3)/2), rho = 0.005 sqrt(7).
  const double rho2 = 0.005 * std::sqrt(7.0);
  const double sphi2 = std::sqrt(1.0 - std::pow((0.125 - rho2) / 0.15, 2));
  CHECK(k.q_a[1] == Approx(std::atan(std::sqrt(3.0) / 2.0)).epsilon(1e-14));
  CHECK(k.q_a[2] == Approx(-std::atan(std::sqrt(3.0) / 2.0)).epsilon(1e-14));
  CHECK(k.q_a[4] == Approx(-0.075 - 0.15 * sphi2).epsilon(1e-14));
  CHECK(k.q_a[5] == Approx(-0.075 - 0.15 * sphi2).epsilon(1e-14));
  // Revolute point B_1 on the base circle at height d_1; link length preserved.
  CHECK(k.B[0].isApprox(Eigen::Vector3d(0.125, 0.0, k.q_a[3]), 1e-14));
  for (int i = 0; i < 3; ++i) CHECK((k.C[i] - k.B[i]).norm() == Approx(0.150).epsilon(1e-14));
}

TEST_CASE("Analytic J^-1 and dphi/dx agree with central differences to 1e-7 relative") {
  const Machine m;
  const double h = 1e-6;
  for (double t : {0.0, 0.13, 0.4, 0.77, 1.1, 2.5, 7.3}) {
    const Vector6d x = hemisphere_at_time(t);
    PkmKinematics k;
    inverse_kinematics(m, x, k);
    for (int j = 0; j < 6; ++j) {
      Vector6d xp = x, xm = x;
      xp[j] += h;
      xm[j] -= h;
      PkmKinematics kp, km;
      inverse_kinematics(m, xp, kp);
      inverse_kinematics(m, xm, km);
      const Vector6d fd_q = (kp.q_a - km.q_a) / (2 * h);
      const Eigen::Vector3d fd_phi = (kp.phi() - km.phi()) / (2 * h);
      INFO("t = " << t << ", column " << j);
      CHECK((k.Jinv.col(j) - fd_q).norm() <= 1e-7 * k.Jinv.col(j).norm());
      CHECK((k.Jphi.col(j) - fd_phi).norm() <= 1e-7 * std::max(k.Jphi.col(j).norm(), 1e-3));
    }
  }
}

TEST_CASE("Bias accelerations (J^-1)_dot x_dot agree with differences of J^-1 along x_dot") {
  const Machine m;
  const Vector6d x = hemisphere_at_time(0.3);
  Vector6d xd;
  xd << 0.02, -0.01, 0.015, 0.3, -0.2, 0.5;
  PkmKinematics k;
  inverse_kinematics(m, x, k);
  kinematic_rates(m, xd, k);
  const double h = 1e-6;
  PkmKinematics kp, km;
  inverse_kinematics(m, x + h * xd, kp);
  inverse_kinematics(m, x - h * xd, km);
  const Vector6d fd = (kp.Jinv - km.Jinv) / (2 * h) * xd;
  CHECK((k.qddot_bias - fd).norm() <= 1e-7 * fd.norm());
  const Eigen::Vector3d fd_phi = (kp.Jphi - km.Jphi) / (2 * h) * xd;
  CHECK((k.phiddot_bias - fd_phi).norm() <= 1e-7 * fd_phi.norm());
  CHECK((k.qdot_a - k.Jinv * xd).norm() <= 1e-15 * k.qdot_a.norm());
}

TEST_CASE("J is the inverse of J^-1 and the fast conditioning matches an SVD") {
  const Machine m;
  for (double t : {0.0, 0.2, 0.5, 1.0, 3.3}) {
    const Vector6d x = hemisphere_at_time(t);
    PkmKinematics k;
    inverse_kinematics(m, x, k);
    jacobian_and_conditioning(m, k);
    REQUIRE(k.status != SingularityStatus::singular);
    CHECK((k.J * k.Jinv - Matrix6d::Identity()).norm() <= 1e-12 * k.cond);
    const Conditioning exact = exact_conditioning(m, k);
    CHECK(k.sigma_min == Approx(exact.singular_values[5]).epsilon(1.5e-3));
    CHECK(k.sigma_max == Approx(exact.singular_values[0]).epsilon(1.5e-3));
    CHECK(k.sigma_min >= exact.singular_values[5] * (1 - 1e-12));  // estimated from above
    CHECK(exact.cond_raw > exact.cond);                            // the raw J^-1 mixes units
  }
}

TEST_CASE("FK(IK(x)) = x over a grid of the workspace in a few Newton iterations") {
  const Machine m;
  int tested = 0, skipped_near_singular = 0;
  for (double px : {-0.02, 0.0, 0.015})
    for (double py : {-0.015, 0.01})
      for (double pz : {-0.075, -0.055})
        for (double alpha : {0.0, 1.3, -2.4})
          for (double beta : {38 * kDeg, 45 * kDeg, 55 * kDeg})
            for (double gamma : {0.0, 0.4}) {
              Vector6d x;
              x << px, py, pz, alpha, beta, gamma;
              if (!check_pose(m, x).ok()) continue;
              PkmKinematics k;
              inverse_kinematics(m, x, k);
              jacobian_and_conditioning(m, k);
              if (k.status != SingularityStatus::ok) {
                ++skipped_near_singular;
                continue;
              }
              Vector6d guess = x;
              guess.head<3>() += Eigen::Vector3d(1e-3, -5e-4, 8e-4);
              guess.tail<3>() += Eigen::Vector3d(0.02, -0.01, 0.015);
              const FkResult fk = forward_kinematics(m, k.q_a, guess);
              INFO("x = " << x.transpose());
              CHECK(fk.iterations <= 8);
              CHECK(fk.residual_length <= 1e-12);
              CHECK(fk.residual_angle <= 1e-12);
              // Pose error bounded by the conditioning times the joint tolerance.
              CHECK((fk.x - x).head<3>().cwiseAbs().maxCoeff() <= 1e-12 * k.cond);
              CHECK((fk.x - x).tail<3>().cwiseAbs().maxCoeff() <= 1e-12 * k.cond);
              ++tested;
            }
  CHECK(tested >= 150);
  CHECK(skipped_near_singular < tested / 4);
}

TEST_CASE("FK fails loudly instead of returning a wrong pose") {
  const Machine m;
  const Vector6d guess = hemisphere_pose(45 * kDeg, 0.0);
  Vector6d q = ik(m, guess);
  q[3] += 0.5;  // slider 1 half a metre above the others: no pose fits
  CHECK_THROWS_AS(forward_kinematics(m, q, guess), NumericalError);
  Vector6d bad = q;
  bad[0] = std::nan("");
  CHECK_THROWS_AS(forward_kinematics(m, bad, guess), InputError);
  FkOptions few;
  few.max_iterations = 1;
  const Vector6d q_ok = ik(m, hemisphere_pose(46 * kDeg, 0.2));
  CHECK_THROWS_WITH(forward_kinematics(m, q_ok, guess, few),
                    Catch::Contains("no convergence in 1 Newton iterations"));
}

TEST_CASE("FK warm-started by the chord gives Newton's pose along a path, with J at that pose") {
  // The drive's use: one read per 50 kHz tick along the paper's hemisphere path, each from the
  // previous tick's pose, through a model whose geometry differs from the machine that moved.
  const Machine m;
  Machine model = m;
  model.r_pf *= 1.001;
  FkChord chord;
  PkmKinematics k_chord, k_newton;
  Vector6d x_prev = hemisphere_at_time(0.0);
  int chord_iterations = 0, newton_iterations = 0, ticks = 0;
  for (double t = 2e-5; t < 0.02; t += 2e-5, ++ticks) {
    const Vector6d q = ik(m, hemisphere_at_time(t));
    const FkResult a = forward_kinematics(model, q, x_prev, FkOptions{}, k_chord, chord);
    const FkResult b = forward_kinematics(model, q, x_prev, FkOptions{}, k_newton);
    // Both meet the tolerances, so they agree to about the tolerance (1e-12 m and rad).
    REQUIRE((a.x - b.x).cwiseAbs().maxCoeff() <= 2e-12);
    REQUIRE(a.residual_length <= 1e-12);
    REQUIRE(a.residual_angle <= 1e-12);
    REQUIRE(chord.valid);
    REQUIRE((chord.J * k_chord.Jinv - Matrix6d::Identity()).cwiseAbs().maxCoeff() <= 1e-10);
    chord_iterations += a.iterations;
    newton_iterations += b.iterations;
    x_prev = a.x;
  }
  // The chord needs no factorization and no more iterations than Newton.
  INFO("chord " << chord_iterations << ", Newton " << newton_iterations << " over " << ticks);
  CHECK(chord_iterations <= newton_iterations);
}

TEST_CASE(
    "FK with the chord agrees with Newton at random poses of the workspace, near-singular ones "
    "included, from warm starts 1 nm to 1 mm away") {
  // The chord's J comes from a pose a random distance away (a stale warm start), the guess is
  // that pose: every answer must meet the tolerances and match plain Newton's to the joint
  // tolerance amplified by the conditioning.
  const Machine m;
  Uniform pick(20261220);
  int tested = 0, near_singular = 0, chord_used = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const Vector6d x = random_box_pose(pick, 36 * kDeg);
    if (!check_pose(m, x).ok()) continue;
    PkmKinematics k;
    inverse_kinematics(m, x, k);
    jacobian_and_conditioning(m, k);
    if (k.status == SingularityStatus::singular) continue;
    const double d = std::pow(10.0, pick(-9.0, -3.0));  // m; the angles move d / 0.01 m rad
    Vector6d dir;
    for (int i = 0; i < 6; ++i) dir[i] = pick(-1.0, 1.0);
    Vector6d x0 = x;
    x0.head<3>() += d * dir.head<3>();
    x0.tail<3>() += (d / 0.01) * dir.tail<3>();
    if (!check_pose(m, x0).ok()) continue;
    FkChord chord;
    PkmKinematics k0;
    (void)forward_kinematics(m, ik(m, x0), x0, FkOptions{}, k0, chord);
    REQUIRE(chord.valid);
    PkmKinematics ka;
    FkResult a, b;
    try {
      b = forward_kinematics(m, k.q_a, x0);
    } catch (const NumericalError&) {
      continue;  // Newton itself does not converge from there (near the singularity)
    }
    a = forward_kinematics(m, k.q_a, x0, FkOptions{}, ka, chord);
    INFO("x = " << x.transpose() << ", warm start " << d << " m away, cond " << k.cond);
    CHECK(a.residual_length <= 1e-12);
    CHECK(a.residual_angle <= 1e-12);
    CHECK((a.x - b.x).cwiseAbs().maxCoeff() <= 4e-12 * k.cond);
    CHECK((a.x - x).cwiseAbs().maxCoeff() <= 4e-12 * k.cond);
    CHECK((chord.J * ka.Jinv - Matrix6d::Identity()).cwiseAbs().maxCoeff() <= 1e-9 * k.cond);
    if (k.status == SingularityStatus::near_singular) ++near_singular;
    if (a.iterations < b.iterations || a.x != b.x) ++chord_used;
    ++tested;
  }
  CHECK(tested >= 200);
  CHECK(near_singular >= 5);
  CHECK(chord_used >= tested / 4);
}

namespace {

// The kinematics `at` that forward_kinematics() returned against inverse_kinematics() at its
// answer x, in the measures of the test below; updates the worst values.
void compare_with_ik(const Machine& m, const Vector6d& x, const PkmKinematics& at, double& worst_q,
                     double& worst_R, double& worst_J) {
  PkmKinematics ref;
  inverse_kinematics(m, x, ref);
  // Chain i's joint angle and Jacobian rows depend on C_i's direction in the base plane,
  // u_i = C_i,xy / rho_i, whose rounding is amplified by |C_i| / rho_i (rho_i is down to 1 mm
  // and less on random poses, near the base axis): both pose levels carry that much.
  worst_R = std::max(
      {worst_R, (at.R - ref.R).cwiseAbs().maxCoeff(), (at.H - ref.H).cwiseAbs().maxCoeff()});
  const auto rel_row = [](const auto& a, const auto& b) {
    return (a - b).cwiseAbs().maxCoeff() / b.cwiseAbs().maxCoeff();
  };
  for (int i = 0; i < 3; ++i) {
    const double amp = 1.0 + ref.C[i].norm() / ref.rho[i];
    worst_q = std::max({worst_q, std::abs(at.q_a[i] - ref.q_a[i]) / amp,
                        std::abs(at.q_a[3 + i] - ref.q_a[3 + i]) / amp});
    worst_J = std::max({worst_J, rel_row(at.Jinv.row(i), ref.Jinv.row(i)) / amp,
                        rel_row(at.Jinv.row(3 + i), ref.Jinv.row(3 + i)) / amp,
                        rel_row(at.Jphi.row(i), ref.Jphi.row(i)) / amp});
  }
}

}  // namespace

TEST_CASE(
    "FK's chord steps leave the pose level of inverse_kinematics at their answer, to an ulp, "
    "though they take the anchor's trig and joint angles, and the same bits from a guess far off, "
    "and so does inverse_kinematics with an anchor") {
  // With a chord, the guess's joints and the chord steps' pose levels start from the chord's
  // anchor, a pose libm computed up to 1e-3 rad away (sin and cos by the angle sum, theta_i by
  // the small angle from the anchor's C_i: KinematicsAnchor in pkm_kinematics.h). The kinematics at
  // the answer must still be the pose level at that answer: R and H to a few eps entry by entry,
  // the joint angles and the rows of J^-1 and J_phi to a few eps times chain i's amplification
  // of rounding, |C_i| / rho_i. First with a fresh chord (the guess becomes the anchor), guesses
  // off by 1e-10 to 1e-5 m (the angles 100 times that in rad), random poses over the workspace,
  // all azimuths (theta_i across +-pi included); then along the path with one chord, as the
  // drive reads its pose every tick, where the anchor stays behind.
  const Machine m;
  Uniform pick(20261226);
  const double eps = std::numeric_limits<double>::epsilon();
  int tested = 0;
  double worst_q = 0.0, worst_R = 0.0, worst_J = 0.0;
  for (int trial = 0; trial < 1500; ++trial) {
    const Vector6d x = random_box_pose(pick, 36 * kDeg);
    if (!check_pose(m, x).ok()) continue;
    PkmKinematics k;
    inverse_kinematics(m, x, k);
    jacobian_and_conditioning(m, k);
    if (k.status != SingularityStatus::ok) continue;
    const double d = std::pow(10.0, pick(-10.0, -5.0));
    Vector6d guess = x;
    for (int i = 0; i < 3; ++i) {
      guess[i] += d * pick(-1.0, 1.0);
      guess[3 + i] += 100.0 * d * pick(-1.0, 1.0);
    }
    if (!check_pose(m, guess).ok()) continue;
    FkChord chord;
    PkmKinematics k_guess;
    (void)forward_kinematics(m, ik(m, guess), guess, FkOptions{}, k_guess, chord);
    REQUIRE(chord.valid);
    PkmKinematics at;
    FkResult r;
    try {
      r = forward_kinematics(m, k.q_a, guess, FkOptions{}, at, chord);
    } catch (const NumericalError&) {
      continue;
    }
    compare_with_ik(m, r.x, at, worst_q, worst_R, worst_J);
    ++tested;
  }
  INFO(tested << " poses; worst |q_a - IK's|: " << worst_q / eps << " eps times |C_i| / rho_i, R "
              << "and H: " << worst_R / eps << " eps, J^-1 and J_phi rows: " << worst_J / eps
              << " eps times |C_i| / rho_i");
  CHECK(tested >= 500);
  CHECK(worst_q <= 8.0 * eps);
  CHECK(worst_R <= 4.0 * eps);
  CHECK(worst_J <= 8.0 * eps);
  // Along the path, one chord: 20,000 ticks of 20 us with 2 nm and 16 nrad of encoder noise,
  // the guess extrapolated from the last three answers as the simulation does.
  {
    FkChord chord;
    PkmKinematics at;
    Vector6d x1 = hemisphere_at_time(0.0), x2 = x1, x3 = x1;
    std::normal_distribution<double> noise(0.0, 1.0);
    std::mt19937_64 rng(7);
    double q_path = 0.0, R_path = 0.0, J_path = 0.0, farthest = 0.0;
    int anchors = 0;
    Eigen::Vector3d last_anchor = Eigen::Vector3d::Constant(1e9);
    for (int tick = 0; tick < 20000; ++tick) {
      Vector6d q = ik(m, hemisphere_at_time(2e-5 * tick));
      for (int i = 0; i < 3; ++i) {
        q[i] += 1.6e-8 * noise(rng);
        q[3 + i] += 2e-9 * noise(rng);
      }
      const Vector6d guess = 3.0 * (x1 - x2) + x3;
      const FkResult r = forward_kinematics(m, q, guess, x1, FkOptions{}, at, chord);
      x3 = x2;
      x2 = x1;
      x1 = r.x;
      if (chord.anchor.valid && chord.anchor.eta != last_anchor) {
        ++anchors;
        last_anchor = chord.anchor.eta;
      }
      if (chord.anchor.valid)
        farthest = std::max(farthest, (r.x.tail<3>() - chord.anchor.eta).cwiseAbs().maxCoeff());
      if (tick % 10 == 0) compare_with_ik(m, r.x, at, q_path, R_path, J_path);
    }
    INFO(anchors << " anchors over the path, the answer up to " << farthest
                 << " rad from its anchor; worst q_a " << q_path / eps << ", R and H "
                 << R_path / eps << ", J rows " << J_path / eps << " eps");
    CHECK(anchors >= 3);
    CHECK(anchors <= 1000);  // most ticks start from an anchor, not from libm
    CHECK(farthest > 1e-4);
    CHECK(q_path <= 8.0 * eps);
    CHECK(R_path <= 4.0 * eps);
    CHECK(J_path <= 8.0 * eps);
  }
  // inverse_kinematics() with an anchor (the simulated plant's), along the path and across
  // random jumps (which make new anchors), against the plain call.
  {
    KinematicsAnchor anchor;
    PkmKinematics at;
    double q_ik = 0.0, R_ik = 0.0, J_ik = 0.0;
    int anchors = 0;
    Eigen::Vector3d last_anchor = Eigen::Vector3d::Constant(1e9);
    for (int tick = 0; tick < 20000; ++tick) {
      const Vector6d x =
          tick % 1000 == 999 ? random_box_pose(pick, 40 * kDeg) : hemisphere_at_time(2e-5 * tick);
      if (!check_pose(m, x).ok()) continue;
      inverse_kinematics(m, x, at, anchor);
      if (anchor.eta != last_anchor) {
        ++anchors;
        last_anchor = anchor.eta;
      }
      compare_with_ik(m, x, at, q_ik, R_ik, J_ik);
    }
    INFO(anchors << " anchors; worst q_a " << q_ik / eps << ", R and H " << R_ik / eps
                 << ", J rows " << J_ik / eps << " eps");
    CHECK(anchors >= 20);
    CHECK(anchors <= 1000);
    CHECK(q_ik <= 8.0 * eps);
    CHECK(R_ik <= 4.0 * eps);
    CHECK(J_ik <= 8.0 * eps);
    // Outside the workspace it throws as the plain call does, whatever the anchor.
    Vector6d far = hemisphere_at_time(0.0);
    far[0] = 0.4;
    CHECK_THROWS_AS(inverse_kinematics(m, far, at, anchor), InputError);
  }
  // A guess 0.01 rad away: the chord steps do not converge from there (about 0.03 contraction in
  // four steps), and the damped Newton iteration, with libm's pose levels, finishes: the same bits
  // as inverse_kinematics.
  for (int trial = 0; trial < 50; ++trial) {
    const Vector6d x = random_box_pose(pick, 40 * kDeg);
    if (!check_pose(m, x).ok()) continue;
    Vector6d guess = x;
    guess.tail<3>() += Eigen::Vector3d::Constant(0.01);
    guess.head<3>() += Eigen::Vector3d::Constant(1e-4);
    if (!check_pose(m, guess).ok()) continue;
    FkChord chord;
    PkmKinematics k_guess, at, ref;
    (void)forward_kinematics(m, ik(m, guess), guess, FkOptions{}, k_guess, chord);
    FkResult r;
    try {
      r = forward_kinematics(m, ik(m, x), guess, FkOptions{}, at, chord);
    } catch (const NumericalError&) {
      continue;
    }
    inverse_kinematics(m, r.x, ref);
    CHECK(at.q_a == ref.q_a);
    CHECK(at.R == ref.R);
    CHECK(at.Jinv == ref.Jinv);
  }
}

TEST_CASE(
    "With an anchor, the workspace test decides as check_pose at the boundary: FK answers pass "
    "check_pose, and the anchored inverse kinematics throws where the plain one does") {
  // The anchor's trig is libm's to an ulp: at beta within a few ulp of beta_min the series'
  // sin(beta) alone would put a pose on the other side (a review found 34 of 334,690 FK answers
  // 1 ulp below beta_min, which inverse_kinematics refuses). Near a boundary the pose level is
  // libm's (near_workspace_boundary in pkm_kinematics.cpp).
  const Machine m;
  Uniform pick(20261227);
  int converged = 0, refused = 0;
  for (int trial = 0; trial < 40000; ++trial) {
    Vector6d x;
    x << pick(-0.02, 0.02), pick(-0.02, 0.02), pick(-0.08, -0.05), pick(-3.0, 3.0), m.beta_min,
        pick(-0.5, 0.5);
    x[4] = std::nextafter(m.beta_min, 1.0);
    for (int k = 0; k < trial % 4; ++k) x[4] = std::nextafter(x[4], 1.0);
    if (!check_pose(m, x).ok()) continue;
    const double d = std::pow(10.0, pick(-9.0, -6.0));
    Vector6d guess = x;
    for (int i = 0; i < 3; ++i) {
      guess[i] += d * pick(-1.0, 1.0);
      guess[3 + i] += 100.0 * d * pick(-1.0, 1.0);
    }
    guess[4] = x[4] + std::abs(guess[4] - x[4]);  // inside
    if (!check_pose(m, guess).ok()) continue;
    FkChord chord;
    PkmKinematics k_guess, at;
    FkResult r;
    try {
      (void)forward_kinematics(m, ik(m, guess), guess, FkOptions{}, k_guess, chord);
      r = forward_kinematics(m, ik(m, x), guess, FkOptions{}, at, chord);
    } catch (const std::exception&) {
      ++refused;
      continue;
    }
    ++converged;
    INFO("beta = " << r.x[4] << " (beta_min " << m.beta_min << ")");
    REQUIRE(check_pose(m, r.x).ok());
    // The anchored inverse kinematics at poses around the boundary: the plain one's verdict.
    Vector6d y = r.x;
    y[4] = std::nextafter(m.beta_min, trial % 2 == 0 ? 0.0 : 1.0);
    PkmKinematics plain, anchored;
    bool plain_ok = true, anchored_ok = true;
    try {
      inverse_kinematics(m, y, plain);
    } catch (const InputError&) {
      plain_ok = false;
    }
    try {
      inverse_kinematics(m, y, anchored, chord.anchor);
    } catch (const InputError&) {
      anchored_ok = false;
    }
    REQUIRE(plain_ok == anchored_ok);
  }
  INFO(converged << " converged, " << refused << " refused");
  CHECK(converged > 20000);
}

TEST_CASE(
    "FK with the chord stops after one step when the next step would be within half the "
    "tolerances, as accurate as the second step") {
  // The drive's reading with encoder noise: J from the last tick, a guess up to 1e-10 m and rad
  // off (the noise's second order: 1.15e-10 at most over a 4 s draw of the default campaign).
  // One chord step gains about five digits (J changes by ~1e-5 relative over the tick), down to
  // the floor the residual's rounding sets (the conditioning times eps: up to ~1e-12 rad in
  // alpha on this path, where Newton from the same guess is 0.93e-12 off too). That step is
  // larger than the 1e-12 tolerances; the next one, J r, mostly is not. Without the next-step
  // test the loop took a second step and a second pose level every time.
  const Machine m;
  Uniform pick(20261224);
  int tested = 0, one_step = 0;
  for (double t = 0.1; t < 4.0; t += 0.1) {
    const Vector6d x = hemisphere_at_time(t);
    const Vector6d x_last = hemisphere_at_time(t - 2e-5);  // the tick before
    FkChord chord;
    PkmKinematics k;
    (void)forward_kinematics(m, ik(m, x_last), x_last, FkOptions{}, k, chord);
    REQUIRE(chord.valid);
    Vector6d guess = x;
    for (int i = 0; i < 6; ++i) guess[i] += 1e-10 * pick(-1.0, 1.0);
    const Vector6d q = ik(m, x);
    const FkResult a = forward_kinematics(m, q, guess, FkOptions{}, k, chord);
    const FkResult newton = forward_kinematics(m, q, guess);
    CHECK(a.residual_length <= 1e-12);
    CHECK(a.residual_angle <= 1e-12);
    // As close to the pose whose joints were given as Newton's answer is, within the floor.
    CHECK((a.x - x).cwiseAbs().maxCoeff() <= 2e-12);
    CHECK((a.x - newton.x).cwiseAbs().maxCoeff() <= 2e-12);
    // J and the pose level are those of the returned pose.
    CHECK((chord.J * k.Jinv - Matrix6d::Identity()).cwiseAbs().maxCoeff() <= 1e-10);
    CHECK(k.x == a.x);
    if (a.iterations == 1) {
      ++one_step;
      // It stopped because the step it would take next is within half the tolerances.
      PkmKinematics kx;
      inverse_kinematics(m, a.x, kx);
      Vector6d r = kx.q_a - q;
      const Vector6d next = chord.J * r;
      CHECK(next.head<3>().cwiseAbs().maxCoeff() <= 0.5e-12);
      CHECK(next.tail<3>().cwiseAbs().maxCoeff() <= 0.5e-12);
    }
    ++tested;
  }
  CHECK(tested == 39);
  INFO(one_step << " of " << tested << " readings in one step");
  CHECK(one_step >= 35);
}

TEST_CASE("FK with a chord from a distant pose falls back to Newton and finds the same pose") {
  const Machine m;
  FkChord chord;
  PkmKinematics k;
  // J of a pose 10 deg away in inclination and 60 deg in azimuth: too far for a tenfold
  // contraction.
  const Vector6d far = hemisphere_pose(55 * kDeg, kPi / 3);
  (void)forward_kinematics(m, ik(m, far), far, FkOptions{}, k, chord);
  REQUIRE(chord.valid);
  const Vector6d guess = hemisphere_pose(45 * kDeg, 0.0);
  const Vector6d target = hemisphere_pose(46 * kDeg, 0.2);
  const FkResult a = forward_kinematics(m, ik(m, target), guess, FkOptions{}, k, chord);
  const FkResult newton = forward_kinematics(m, ik(m, target), guess);
  CHECK((a.x - target).cwiseAbs().maxCoeff() <= 1e-11);
  CHECK((chord.J * k.Jinv - Matrix6d::Identity()).cwiseAbs().maxCoeff() <= 1e-10);
  // The first chord step already fails the tenfold contraction, so Newton does all the work:
  // the same iterations and the same pose as Newton alone.
  CHECK(a.iterations == newton.iterations);
  CHECK(a.x == newton.x);
  // An invalid chord is not used at all.
  FkChord invalid;
  invalid.J.setConstant(std::nan(""));
  const FkResult c = forward_kinematics(m, ik(m, target), guess, FkOptions{}, k, invalid);
  CHECK(c.x == newton.x);
  CHECK(invalid.valid);  // refreshed at the returned pose
  // And a failure is still loud with a chord.
  Vector6d q = ik(m, guess);
  q[3] += 0.5;
  CHECK_THROWS_AS(forward_kinematics(m, q, guess, FkOptions{}, k, chord), NumericalError);
}

TEST_CASE(
    "FK with a fallback guess: the guess where it is inside the workspace, the fallback where "
    "it is not, the same bits as the call from that one, and an error if both are outside") {
  const Machine m;
  Machine model = m;
  model.r_pf *= 1.001;
  const Vector6d x_prev = hemisphere_pose(45 * kDeg, 0.0);  // the chord's pose
  const Vector6d target = hemisphere_pose(45 * kDeg, 1e-4);
  // A fallback inside the workspace but far enough that the iteration from it differs.
  const Vector6d fallback = hemisphere_pose(47 * kDeg, 0.3);
  Vector6d outside = target;
  outside[0] = 0.4;  // beyond the links' reach
  REQUIRE_FALSE(check_pose(model, outside).ok());
  const Vector6d q = ik(m, target);
  for (const bool with_chord : {true, false}) {
    INFO((with_chord ? "with a valid chord" : "without one"));
    const auto fresh_chord = [&] {
      FkChord c;
      PkmKinematics k0;
      if (with_chord)
        (void)forward_kinematics(model, ik(model, x_prev), x_prev, FkOptions{}, k0, c);
      return c;
    };
    const auto from = [&](const Vector6d& guess, PkmKinematics& k, FkChord& c) {
      return forward_kinematics(model, q, guess, FkOptions{}, k, c);
    };
    FkChord cg = fresh_chord(), cf = fresh_chord();
    PkmKinematics kg, kf;
    const FkResult from_guess = from(target, kg, cg), from_fallback = from(fallback, kf, cf);
    // The two starts are told apart by their iterations.
    REQUIRE(from_guess.iterations != from_fallback.iterations);
    // The call with both guesses is the call from `used`, bit for bit.
    const auto same_as = [&](const Vector6d& guess, const FkResult& used, const PkmKinematics& ku,
                             const FkChord& cu) {
      FkChord c = fresh_chord();
      PkmKinematics k;
      const FkResult r = forward_kinematics(model, q, guess, fallback, FkOptions{}, k, c);
      CHECK(r.x == used.x);
      CHECK(r.iterations == used.iterations);
      CHECK(c.J == cu.J);
      CHECK(k.Jinv == ku.Jinv);
    };
    same_as(target, from_guess, kg, cg);      // inside: the guess, not the fallback
    same_as(outside, from_fallback, kf, cf);  // outside: the fallback
    // Both outside: the workspace error.
    FkChord c3 = fresh_chord();
    PkmKinematics k3;
    CHECK_THROWS_AS(forward_kinematics(model, q, outside, outside, FkOptions{}, k3, c3),
                    InputError);
  }
}

TEST_CASE("Poses outside the workspace are rejected with the reason and the chain") {
  const Machine m;
  Vector6d far = hemisphere_pose(45 * kDeg, 0.0);
  far[0] = 0.4;  // beyond the reach of the links
  CHECK(check_pose(m, far).issue == PoseIssue::link_unreachable);
  CHECK(check_pose(m, far).reach_margin < 0.0);
  CHECK_THROWS_WITH(ik(m, far), Catch::Contains("cannot reach") && Catch::Contains("chain"));
  Vector6d vertical = hemisphere_pose(45 * kDeg, 0.0);
  vertical[4] = 0.5 * kDeg;  // below beta_min = 1 deg
  CHECK(check_pose(m, vertical).issue == PoseIssue::euler_singular);
  CHECK_THROWS_WITH(ik(m, vertical), Catch::Contains("Euler singularity"));
  Vector6d nan = vertical;
  nan[2] = std::nan("");
  CHECK(check_pose(m, nan).issue == PoseIssue::not_finite);
  CHECK_THROWS_AS(ik(m, nan), InputError);
  CHECK(check_pose(m, hemisphere_pose(45 * kDeg, 1.0)).ok());
}

TEST_CASE("The hemisphere path crosses a parallel singularity near sigma = 35.25 deg") {
  const Machine m;
  auto det_at = [&](double sigma, double omega) {
    PkmKinematics k;
    inverse_kinematics(m, hemisphere_pose(sigma, omega), k);
    jacobian_and_conditioning(m, k);
    return k.det_Jinv_scaled;
  };
  for (double omega : {0.0, 0.7, 2.1}) {
    // det J^-1 changes sign between 35 and 36 deg; bisect to the crossing.
    double lo = 35.0 * kDeg, hi = 36.0 * kDeg;
    REQUIRE(det_at(lo, omega) * det_at(hi, omega) < 0.0);
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (lo + hi);
      (det_at(lo, omega) * det_at(mid, omega) <= 0.0 ? hi : lo) = mid;
    }
    const double sigma_star = 0.5 * (lo + hi) / kDeg;
    INFO("omega = " << omega << ": det J^-1 = 0 at sigma = " << sigma_star << " deg");
    CHECK(sigma_star == Approx(35.25).margin(0.05));
    PkmKinematics k;
    inverse_kinematics(m, hemisphere_pose(sigma_star * kDeg, omega), k);
    jacobian_and_conditioning(m, k);
    CHECK(k.status != SingularityStatus::ok);
    CHECK(k.sigma_min < 1e-6);
  }
  // Elsewhere on the path's range (35..55 deg) the margin is kept and stated.
  for (double sigma = 37.0; sigma <= 55.0; sigma += 0.5) {
    PkmKinematics k;
    inverse_kinematics(m, hemisphere_pose(sigma * kDeg, 0.3), k);
    jacobian_and_conditioning(m, k);
    INFO("sigma = " << sigma);
    CHECK(k.status == SingularityStatus::ok);
    CHECK(k.sigma_min > m.singular_sigma_warn);
  }
  // At the path's lowest inclination (35 deg) the pose is flagged.
  PkmKinematics k;
  inverse_kinematics(m, hemisphere_pose(35.0 * kDeg, 0.0), k);
  jacobian_and_conditioning(m, k);
  CHECK(k.status == SingularityStatus::near_singular);
}

TEST_CASE(
    "ConditioningDetail::status gives the estimates' status and J at random poses, near-singular "
    "and singular ones included, and decides most of them by the Frobenius bound alone") {
  const Machine m;
  Uniform pick(20261221);
  int tested = 0, by_bound = 0, near = 0;
  const auto compare = [&](const Vector6d& x) {
    if (!check_pose(m, x).ok()) return;
    PkmKinematics a, b;
    inverse_kinematics(m, x, a);
    b = a;
    jacobian_and_conditioning(m, a);
    jacobian_and_conditioning(m, b, ConditioningDetail::status);
    INFO("x = " << x.transpose() << ", sigma_min " << a.sigma_min);
    CHECK(a.status == b.status);
    CHECK(a.det_Jinv_scaled == b.det_Jinv_scaled);
    if (a.status != SingularityStatus::singular) CHECK(a.J == b.J);
    if (std::isnan(b.sigma_min)) {
      ++by_bound;
      CHECK(a.status == SingularityStatus::ok);
    } else {
      CHECK(b.sigma_min == a.sigma_min);  // the estimates themselves where the bound cannot decide
    }
    if (a.status == SingularityStatus::near_singular) ++near;
    // The same through the chord of the forward kinematics at x.
    FkChord chord;
    PkmKinematics at_x;
    try {
      (void)forward_kinematics(m, a.q_a, x, FkOptions{}, at_x, chord);
    } catch (const NumericalError&) {
      return;  // singular there
    }
    if (!chord.valid) return;
    PkmKinematics c = at_x, d = at_x, e = at_x;
    jacobian_and_conditioning(m, c);
    jacobian_and_conditioning(m, e, ConditioningDetail::status);
    conditioning_from_chord(m, chord, d, ConditioningDetail::status);
    CHECK(c.status == d.status);
    CHECK(d.det_Jinv_scaled == e.det_Jinv_scaled);
    if (c.status != SingularityStatus::singular) CHECK(c.J == d.J);
    // The chord's stored norms decide as the matrices' own do (the same bits): the bound
    // decides the same poses, and where it cannot, the estimates are the same.
    CHECK(std::isnan(d.sigma_min) == std::isnan(e.sigma_min));
    if (!std::isnan(e.sigma_min)) {
      CHECK(d.sigma_min == e.sigma_min);
      CHECK(d.sigma_max == e.sigma_max);
      CHECK(d.cond == e.cond);
    }
    if (e.status != SingularityStatus::singular) CHECK(d.J == e.J);
    ++tested;
  };
  for (int trial = 0; trial < 400; ++trial) compare(random_box_pose(pick, 30 * kDeg));
  // Over the workspace the bound decides most poses.
  INFO(by_bound << " of " << tested << " random poses decided by the bound");
  CHECK(tested >= 300);
  CHECK(by_bound >= tested / 2);
  // The paper's path through its parallel singularity at sigma = 35.25 deg, finely: there the
  // estimates decide (near_singular, singular).
  const int by_bound_random = by_bound;
  for (int i = 0; i <= 400; ++i) compare(hemisphere_pose((34.5 + 1.5 * i / 400.0) * kDeg, 0.3));
  CHECK(near >= 10);
  CHECK(by_bound - by_bound_random < 400);
}

TEST_CASE(
    "conditioning_from_chord with a chord that holds no Jacobian (never refreshed) reports the "
    "pose "
    "singular, as jacobian_and_conditioning does for a singular matrix, in both details",
    "[kinematics]") {
  // Outside its precondition (chord.valid), but a singularity check must not answer "ok" for
  // a chord whose J_scaled is zero and whose norms are still their initial 0.
  const Machine m;
  PkmKinematics k;
  inverse_kinematics(m, hemisphere_pose(45.0 * kDeg, 0.3), k);
  const FkChord never_refreshed;
  REQUIRE_FALSE(never_refreshed.valid);
  for (const ConditioningDetail detail :
       {ConditioningDetail::status, ConditioningDetail::estimates}) {
    PkmKinematics c = k;
    conditioning_from_chord(m, never_refreshed, c, detail);
    CHECK(c.status == SingularityStatus::singular);
  }
}

TEST_CASE(
    "the angle wrap's shortcut is exact: IEEE remainder(a, 2 pi) returns a itself for every "
    "|a| <= pi and differs just above",
    "[kinematics]") {
  // wrap_angle (pkm_kinematics.cpp) returns a without calling remainder when |a| <= pi; this is
  // the property of libm's remainder that makes that the same bits.
  const double two_pi = 2.0 * kPi;
  auto same_bits = [](double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; };
  std::mt19937_64 rng(43);
  std::uniform_real_distribution<double> u(-kPi, kPi);
  std::uniform_int_distribution<int> e(-1074, 1);
  for (int i = 0; i < 200000; ++i) {
    const double a = i % 2 == 0 ? u(rng) : std::ldexp(u(rng) / kPi, e(rng));  // tiny ones too
    REQUIRE(same_bits(std::remainder(a, two_pi), a));
  }
  for (const double a :
       {kPi, -kPi, 0.0, -0.0, std::nextafter(kPi, 0.0), std::numeric_limits<double>::denorm_min()})
    CHECK(same_bits(std::remainder(a, two_pi), a));
  const double above = std::nextafter(kPi, 4.0);
  CHECK_FALSE(same_bits(std::remainder(above, two_pi), above));
}

TEST_CASE(
    "J from jacobian_and_conditioning is, bit for bit, the inverse by Gauss-Jordan on whole rows "
    "of the dimensionless J^-1, on random badly scaled, rank-deficient and singular matrices",
    "[kinematics]") {
  // The reference: the textbook Gauss-Jordan with partial pivoting on [A | I], every step on
  // whole rows (what pkm_kinematics.cpp's inverse updated before it skipped the columns that are
  // not read again, and now works in place, without the identity's columns that have not been
  // reached yet). The in-place version can differ from it only in the sign of an exact zero,
  // where a multiplier is exactly 0; these matrices have none outside their singular rows, so
  // the bits are compared. The scalings are those of PkmKinematics::J's documentation:
  // A = S_q J^-1 S_x^-1 with S_q = diag(r_b I, I), S_x = diag(I, r_pf I), and J = S_x^-1 A^-1 S_q.
  const auto reference = [](const Matrix6d& A, Matrix6d& inv) {
    Eigen::Matrix<double, 6, 12, Eigen::RowMajor> W;
    W.leftCols<6>() = A;
    W.rightCols<6>().setIdentity();
    double det = 1.0;
    for (int k = 0; k < 6; ++k) {
      int p = k;
      for (int i = k + 1; i < 6; ++i)
        if (std::abs(W(i, k)) > std::abs(W(p, k))) p = i;
      if (p != k) W.row(k).swap(W.row(p)), det = -det;
      const double pivot = W(k, k);
      det *= pivot;
      if (pivot == 0.0) return 0.0;
      W.row(k) *= 1.0 / pivot;
      for (int i = 0; i < 6; ++i)
        if (i != k) W.row(i) -= W(i, k) * W.row(k);
    }
    inv = W.rightCols<6>();
    return det;
  };
  const auto same_bits = [](const auto& a, const auto& b) {
    return std::memcmp(&a, &b, sizeof a) == 0;
  };
  const Machine m;
  std::mt19937_64 rng(47);
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> e(-12.0, 12.0);
  int singular = 0, compared = 0;
  for (int t = 0; t < 20000; ++t) {
    PkmKinematics k;
    for (int i = 0; i < 36; ++i)
      k.Jinv.data()[i] = n(rng) * std::pow(10.0, t % 3 == 0 ? e(rng) : 0);
    if (t % 7 == 0) k.Jinv.row(t % 6).setZero();               // exactly singular
    if (t % 11 == 0) k.Jinv.col(t % 5) = 3.0 * k.Jinv.col(5);  // rank-deficient
    if (t % 13 == 0) k.Jinv.row(1) = k.Jinv.row(0);            // ties in the pivot search
    Matrix6d A = k.Jinv;
    A.topRows<3>() *= m.r_base;
    A.rightCols<3>() /= m.r_pf;
    Matrix6d Js;
    const double det = reference(A, Js);
    jacobian_and_conditioning(
        m, k, t % 2 == 0 ? ConditioningDetail::status : ConditioningDetail::estimates);
    INFO("trial " << t);
    REQUIRE(same_bits(k.det_Jinv_scaled, det));
    if (k.status == SingularityStatus::singular) {
      ++singular;
      continue;
    }
    Js.bottomRows<3>() /= m.r_pf;
    Js.leftCols<3>() *= m.r_base;
    REQUIRE(same_bits(k.J, Js));
    ++compared;
  }
  CHECK(singular > 2000);
  CHECK(compared > 10000);
}

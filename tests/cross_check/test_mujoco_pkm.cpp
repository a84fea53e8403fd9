// The machine model against MuJoCo (issue 11, item 3): the same 3-PPRS machine built in an
// independent multibody engine from the same Machine parameters (cross_check/mujoco_pkm.h).
#include <catch2/catch.hpp>

#include <fstream>
#include <sstream>

#include "cross_check/mujoco_pkm.h"
#include "specs/spec_file.h"

using namespace ccs;

TEST_CASE(
    "cross-check: MuJoCo's machine reproduces our inverse and forward dynamics and an "
    "open-loop run along the default path",
    "[cross_check]") {
  const SpecFile spec =
      load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs_generated.toml");
  const ReferencePath path = spec.verification->make_path();
  for (double rpm : {0.0, 200000.0}) {
    const CrossCheckResult r = cross_check_path(spec.machine, path, rpm, 21, 0.2, 1e-4);
    WARN("rpm " << rpm << ": inverse " << r.max_rel_inverse << ", forward " << r.max_rel_forward
                << " (force space " << r.max_rel_forward_backward << "), connect "
                << r.max_connect_residual << " m, run " << r.run_difference << " of "
                << r.run_travel);
    INFO("rpm " << rpm << ": inverse " << r.max_rel_inverse << ", forward " << r.max_rel_forward
                << " (in force space " << r.max_rel_forward_backward << "), connect "
                << r.max_connect_residual << " m, run " << r.run_difference << " of "
                << r.run_travel);
    // Measured (2026-12-20): inverse 8.5e-12, forward 7.8e-9 / 1.1e-8 (force space below 1e-11),
    // MuJoCo's connect residual 8.7e-14 m, run 2.0e-7 / 7.1e-8 relative. The thresholds leave
    // a decade; a wrong inertia convention (a link's axial inertia about the wrong axis) or a
    // missing term moves these by 1e-3 or more.
    CHECK(r.max_rel_inverse < 1e-10);
    CHECK(r.max_rel_forward < 1e-7);
    CHECK(r.max_rel_forward_backward < 1e-10);
    CHECK(r.max_connect_residual < 1e-12);
    CHECK(r.run_rel() < 2e-6);
  }
}

TEST_CASE("cross-check: the comparison sees a 1 % link mass and a spindle left out",
          "[cross_check]") {
  const SpecFile spec =
      load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs_generated.toml");
  const ReferencePath path = spec.verification->make_path();
  const PathSample ps = path.sample(0.7);
  const Vector6d x = ps.pose(), xd = ps.pose_dot(), xdd = ps.pose_ddot();
  const double w = 200000.0 * 2.0 * M_PI / 60.0;
  PkmData ours;
  evaluate(spec.machine, x, xd, SpindleState{w, 0.0}, ours);
  const Vector6d tau = inverse_dynamics(ours, xdd, Vector6d::Zero());
  const auto rel = [&](const Vector6d& other) { return (other - tau).norm() / tau.norm(); };

  MujocoPkm same(spec.machine, x);
  same.set_state(x, xd, w);
  const double agree = rel(same.inverse_dynamics(xdd, 0.0));
  // 1 % on the links' mass.
  Machine heavier = spec.machine;
  heavier.m_link *= 1.01;
  MujocoPkm heavy(heavier, x);
  heavy.set_state(x, xd, w);
  const double mass = rel(heavy.inverse_dynamics(xdd, 0.0));
  // The spindle left out of MuJoCo's run.
  same.set_state(x, xd, 0.0);
  const double spin = rel(same.inverse_dynamics(xdd, 0.0));
  WARN("agreement " << agree << ", 1 % link mass " << mass << ", spindle ignored " << spin);
  CHECK(agree < 1e-10);
  CHECK(mass > 1e4 * agree);
  CHECK(spin > 1e4 * agree);
}

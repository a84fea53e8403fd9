// No heap allocation per control cycle: a counting replacement of the global operator new for
// this test executable (test_control), read around ControlLaw::update().
#include <catch2/catch.hpp>

#include "tests/common/allocation_counter.h"

#include <atomic>
#include <cstdlib>
#include <new>
#include <numbers>

#include "control/control_law.h"

using namespace ccs;

TEST_CASE(
    "ControlLaw::update allocates nothing, with a dynamic K* and in every mode, on the "
    "hemisphere and through a figure eight's inflection") {
  HemispherePathParams hp;
  hp.sigma_centre = std::numbers::pi / 4 + 3 * std::numbers::pi / 180;
  hp.sigma_amplitude = 7 * std::numbers::pi / 180;
  // The hemisphere (Frenet frame) and a figure eight through its inflection (axis frame).
  FigureEightPathParams fp;
  fp.centre = {0.03 * std::cos(std::numbers::pi / 4), 0.0,
               -0.08 + 0.03 * std::sin(std::numbers::pi / 4)};
  fp.size = 0.002;
  fp.period = 2.0;
  fp.phase = -0.05;  // th = 0 (the inflection) at t = 0.016 s
  fp.euler = {0.0, std::numbers::pi / 4, 0.0};
  const Machine m;
  // A 4-state controller, large enough for Eigen to use its general matrix-vector kernels.
  DiscreteController dc;
  dc.Ad = 0.5 * Eigen::MatrixXd::Identity(4, 4);
  dc.Bd = Eigen::MatrixXd::Constant(4, 6, 1.0);
  dc.Cd = Eigen::MatrixXd::Constant(3, 4, 0.1);
  dc.Dd = table_ii_k1();
  dc.sample_time = 1e-4;
  for (const ReferencePath& path : {ReferencePath(hp), ReferencePath(fp)}) {
    for (const ControlMode mode : {ControlMode::contour_lag, ControlMode::axial}) {
      for (const bool check : {true, false}) {
        for (const ContourEstimate est :
             {ContourEstimate::circular, ContourEstimate::frame_projection}) {
          ControlLawConfig cfg;
          cfg.linear = dc;
          cfg.mode = mode;
          cfg.conditioning_check = check;
          cfg.estimate = est;
          ControlLaw law(m, cfg);
          const SpindleState spin{2e4, 0.0};
          double sum = 0.0;
          const long before = ccs_test::allocation_count();
          for (int k = 0; k < 1000; ++k) {
            const PathSample s = path.sample(1e-4 * k);
            Vector6d x = s.pose();
            x[0] += 1e-6;
            sum += law.update(s, x, s.pose_dot(), spin, 1e-4).tau_qa.sum();
          }
          // A failed tick (outside the workspace) does not allocate either.
          Vector6d bad = path.sample(0.0).pose();
          bad[4] = 0.0;
          sum += law.update(path.sample(0.0), bad, Vector6d::Zero(), spin, 1e-4).tau_qa.sum();
          CHECK(ccs_test::allocation_count() - before == 0);
          CHECK(std::isfinite(sum));
        }
      }
    }
  }
}

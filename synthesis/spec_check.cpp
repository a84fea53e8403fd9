// The spec-only checks of validate_design_inputs (design.h): what `synthesize --check` can find
// without running the design.
#include <fmt/format.h>

#include <Eigen/LU>

#include "plant_models/errors.h"
#include "synthesis/design.h"
#include "synthesis/verify.h"

namespace ccs {

void validate_design_inputs(const SpecFile& spec) {
  check_verification_budget(spec);
  const GeneralizedPlant& P = spec.plant;
  for (const ControllerSpec& c : spec.controllers) {
    // A design that fails its solver's own check (NumericalError) is not bad input: the design
    // leaves that sample out and says why (design.h: SampleResult::designed).
    StateSpace K, Kd;
    try {
      K = sample_controller(spec, P, c);
      if (spec.domain == DesignDomain::kSampled) Kd = sample_controller_discrete(spec, P, c, K);
    } catch (const NumericalError&) {
      continue;
    }
    // The sampled domain's gain (for LQR: the sampled-cost DARE's).
    if (spec.domain == DesignDomain::kSampled) {
      const Eigen::MatrixXd IDd = Eigen::MatrixXd::Identity(P.n_u(), P.n_u()) - Kd.D * P.D_yu;
      if (!Eigen::FullPivLU<Eigen::MatrixXd>(IDd).isInvertible())
        throw InputError(fmt::format(
            "{}: the sampled loop with this controller is ill-posed: I - D_K D_yu is singular "
            "for its sampled-domain gain",
            spec.where(c.key_path)));
    }
    const Eigen::MatrixXd IminusDD = Eigen::MatrixXd::Identity(P.n_u(), P.n_u()) - K.D * P.D_yu;
    if (!Eigen::FullPivLU<Eigen::MatrixXd>(IminusDD).isInvertible())
      throw InputError(fmt::format(
          "{}: the loop with this controller is ill-posed: I - D_K D_yu is singular (the "
          "controller's feedthrough cancels the plant's)",
          spec.where(c.key_path)));
    ClosedLoop cl;
    try {
      cl = closed_loop(P, K);
    } catch (const InputError& e) {
      throw InputError(fmt::format("{}: {}", spec.where(c.key_path), e.what()));
    } catch (const NumericalError& e) {
      throw InputError(fmt::format("{}: {}", spec.where(c.key_path), e.what()));
    }
    const StateSpace& H = cl.H;
    if (!H.A.allFinite() || !H.B.allFinite() || !H.C.allFinite() || !H.D.allFinite())
      throw InputError(fmt::format(
          "{}: the closed loop with this controller overflows (entries beyond 1e308): the plant "
          "matrices or the gains are out of any physical scale",
          spec.where(c.key_path)));
    for (const MeasureSpec& m : spec.specs) {
      // A held sequence has finite power: on the sampled loop a feedthrough is fine.
      if (m.measure != MeasureKind::kH2 || spec.domain == DesignDomain::kSampled) continue;
      const Eigen::MatrixXd D = select_channels(H, m.inputs, m.outputs).D;
      if (D.size() > 0 && D.cwiseAbs().maxCoeff() != 0.0)
        throw InputError(fmt::format(
            "{}: an H2 spec needs a strictly proper map, but with sample '{}' the closed loop has "
            "a direct feedthrough from its inputs to its outputs (max |D| = {:.3g}, from D_zw + "
            "D_zu K D_yw): its H2 norm is infinite. Use hinf or peak_to_peak, or outputs without "
            "feedthrough",
            spec.where(m.key_path + ".measure"), c.name, D.cwiseAbs().maxCoeff()));
    }
  }
}

}  // namespace ccs

// ccsynth._ccsynth: the compiled part of the Python module (python/ccsynth/__init__.py is the
// user-facing layer). Matrices go in and out as numpy arrays (Eigen <-> numpy copies; they are
// small); simulation traces are numpy views into the C++ vectors, kept alive by the Python
// object that owns them. The GIL is released while a design, a verification or a simulation
// runs. ccs::InputError maps to ccsynth.InputError (a ValueError), ccs::NumericalError to
// ccsynth.NumericalError (a RuntimeError), with the library's messages unchanged.
#include <fmt/format.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "control/control_law.h"
#include "lqr/care.h"
#include "lqr/lqr.h"
#include "plant_models/errors.h"
#include "plant_models/machine.h"
#include "plant_models/pkm_dynamics.h"
#include "plant_models/pkm_kinematics.h"
#include "plant_models/state_space.h"
#include "reports/reports.h"
#include "specs/hinf_norm.h"
#include "specs/machine_table.h"
#include "specs/measures.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/verify.h"
#include "verification/simulation.h"

namespace py = pybind11;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// A design and what was made from it, shared by the Python objects that view into it.
struct DesignSession {
  ccs::SpecFile spec;
  ccs::DesignResult design;
  std::optional<ccs::VerificationReport> verification;
  std::vector<std::string> written;  // output files, when asked for
};

ccs::StateSpace make_ss(const MatrixXd& A, const MatrixXd& B, const MatrixXd& C,
                        const MatrixXd& D) {
  ccs::StateSpace s{A, B, C, D};
  s.validate("ccsynth");
  return s;
}

py::dict ss_dict(const ccs::StateSpace& s, double dt) {
  py::dict d;
  d["A"] = s.A;
  d["B"] = s.B;
  d["C"] = s.C;
  d["D"] = s.D;
  d["dt"] = dt;  // 0: continuous time; else the sample time in s
  return d;
}

py::dict care_dict(const ccs::CareSolution& c) {
  py::dict d;
  d["P"] = c.P;
  d["K"] = c.K;
  d["poles"] = Eigen::VectorXcd(c.closed_loop_poles);
  d["relative_residual"] = c.relative_residual;
  d["newton_steps"] = c.newton_steps;
  return d;
}

// numpy views of a trace's vectors, based on `owner` (the Python object keeping it alive).
py::array view(const std::vector<double>& v, const py::object& owner) {
  return py::array_t<double>({static_cast<py::ssize_t>(v.size())}, {sizeof(double)}, v.data(),
                             owner);
}
template <int N>
py::array view(const std::vector<Eigen::Matrix<double, N, 1>>& v, const py::object& owner) {
  static_assert(sizeof(Eigen::Matrix<double, N, 1>) == N * sizeof(double));
  const double* data = v.empty() ? nullptr : v.front().data();
  return py::array_t<double>({static_cast<py::ssize_t>(v.size()), static_cast<py::ssize_t>(N)},
                             {static_cast<py::ssize_t>(sizeof(Eigen::Matrix<double, N, 1>)),
                              static_cast<py::ssize_t>(sizeof(double))},
                             data, owner);
}

py::dict trace_dict(const ccs::SimulationTrace& tr, const py::object& owner) {
  py::dict d;
  d["t"] = view(tr.t, owner);
  d["x"] = view(tr.x, owner);
  d["x_ref"] = view(tr.x_ref, owner);
  d["eps"] = view(tr.eps, owner);
  d["contour_true"] = view(tr.contour_true, owner);
  d["contour_estimated"] = view(tr.contour_estimated, owner);
  d["lag"] = view(tr.lag, owner);
  d["lag_true"] = view(tr.lag_true, owner);
  d["tau_x"] = view(tr.tau_x, owner);
  d["tau_qa"] = view(tr.tau_qa, owner);
  d["tau_gyro"] = view(tr.tau_gyro, owner);
  d["sigma_min"] = view(tr.sigma_min, owner);
  d["spindle_speed"] = view(tr.spindle_speed, owner);
  return d;
}

py::list limits_list(const std::vector<ccs::LimitCheck>& limits) {
  py::list l;
  for (const auto& c : limits) {
    py::dict d;
    d["name"] = c.name;
    d["value"] = c.value;
    d["limit"] = c.limit;
    d["ok"] = c.ok;
    l.append(d);
  }
  return l;
}

std::vector<std::string> spec_names(const ccs::SpecFile& s) {
  std::vector<std::string> n;
  for (const auto& m : s.specs) n.push_back(m.name);
  return n;
}

ccs::SpecFile load(const std::string& text, const std::string& name, bool is_path) {
  return is_path ? ccs::load_spec_file(text) : ccs::parse_spec(text, name);
}

}  // namespace

PYBIND11_MODULE(_ccsynth, m) {
  m.doc() = "Compiled core of ccsynth (see the package's docstrings).";
  m.attr("__version__") = CCS_VERSION;
  py::register_exception<ccs::InputError>(m, "InputError", PyExc_ValueError);
  py::register_exception<ccs::NumericalError>(m, "NumericalError", PyExc_RuntimeError);

  // ---- measures and Riccati solvers
  m.def(
      "h2",
      [](const MatrixXd& A, const MatrixXd& B, const MatrixXd& C, const MatrixXd& D) {
        return ccs::h2_norm(make_ss(A, B, C, D));
      },
      py::arg("A"), py::arg("B"), py::arg("C"), py::arg("D"),
      py::call_guard<py::gil_scoped_release>());
  m.def(
      "hinf",
      [](const MatrixXd& A, const MatrixXd& B, const MatrixXd& C, const MatrixXd& D, double rel_tol,
         double dt) {
        const ccs::StateSpace s = make_ss(A, B, C, D);
        ccs::HinfNorm n;
        ccs::HinfCertificate cert;
        {
          py::gil_scoped_release release;
          n = dt > 0.0 ? ccs::hinf_norm_discrete(s, dt, rel_tol) : ccs::hinf_norm(s, rel_tol);
          cert = ccs::certify_hinf_bound(s, n.upper, dt > 0.0);
        }
        py::dict d;
        d["upper"] = n.upper;
        d["lower"] = n.lower;
        d["peak_frequency"] = n.peak_frequency;
        d["gap"] = n.gap();
        d["certificate_tries"] = n.certificate_tries;
        d["certified"] = cert.holds;
        d["certificate_margin"] = cert.margin;
        d["certificate_reason"] = cert.reason;
        return d;
      },
      py::arg("A"), py::arg("B"), py::arg("C"), py::arg("D"), py::arg("rel_tol") = 1e-10,
      py::arg("dt") = 0.0);
  m.def(
      "certify_hinf_bound",
      [](const MatrixXd& A, const MatrixXd& B, const MatrixXd& C, const MatrixXd& D, double gamma,
         bool discrete) {
        const ccs::StateSpace s = make_ss(A, B, C, D);
        ccs::HinfCertificate c;
        {
          py::gil_scoped_release release;
          c = ccs::certify_hinf_bound(s, gamma, discrete);
        }
        py::dict d;
        d["holds"] = c.holds;
        d["margin"] = c.margin;
        d["error_bound"] = c.error_bound;
        d["reason"] = c.reason;
        return d;
      },
      py::arg("A"), py::arg("B"), py::arg("C"), py::arg("D"), py::arg("gamma"),
      py::arg("discrete") = false);
  m.def(
      "step_peak",
      [](const MatrixXd& A, const MatrixXd& B, const MatrixXd& C, const MatrixXd& D,
         const VectorXd& input_scale, double rel_tol) {
        const ccs::StateSpace s = make_ss(A, B, C, D);
        ccs::StepPeak p;
        {
          py::gil_scoped_release release;
          p = ccs::step_peak(s, input_scale, rel_tol);
        }
        py::dict d;
        d["peak"] = p.peak;
        d["upper"] = p.upper;
        d["time"] = p.time;
        d["final_value"] = p.final_value;
        d["gap"] = p.gap();
        return d;
      },
      py::arg("A"), py::arg("B"), py::arg("C"), py::arg("D"), py::arg("input_scale") = VectorXd(),
      py::arg("rel_tol") = 1e-10);
  m.def(
      "peak_to_peak",
      [](const MatrixXd& A, const MatrixXd& B, const MatrixXd& C, const MatrixXd& D,
         double rel_tol) {
        const ccs::StateSpace s = make_ss(A, B, C, D);
        ccs::PeakToPeak p;
        {
          py::gil_scoped_release release;
          p = ccs::peak_to_peak(s, rel_tol);
        }
        py::dict d;
        d["norm"] = p.norm;
        d["upper"] = p.upper;
        d["output"] = p.output;
        d["gap"] = p.gap();
        return d;
      },
      py::arg("A"), py::arg("B"), py::arg("C"), py::arg("D"), py::arg("rel_tol") = 1e-10);
  m.def(
      "care",
      [](const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R) {
        ccs::CareSolution c;
        {
          py::gil_scoped_release release;
          c = ccs::solve_care(A, B, Q, R);
        }
        return care_dict(c);
      },
      py::arg("A"), py::arg("B"), py::arg("Q"), py::arg("R"));
  m.def(
      "lqr",
      [](const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R) {
        ccs::CareSolution c;
        {
          py::gil_scoped_release release;
          c = ccs::lqr(A, B, Q, R);
        }
        return care_dict(c);
      },
      py::arg("A"), py::arg("B"), py::arg("Q"), py::arg("R"));

  // ---- the machine
  py::class_<ccs::Machine>(m, "Machine")
      .def(py::init<>())
      .def_static(
          "from_file", [](const std::string& path) { return ccs::load_machine_file(path); },
          py::arg("path"))
      .def("parameters",
           [](const ccs::Machine& mc) {
             py::dict d;
             for (const auto& p : ccs::machine_parameters()) d[p.name] = mc.*(p.member);
             return d;
           })
      .def(
          "evaluate",
          [](const ccs::Machine& mc, const ccs::Vector6d& x, const ccs::Vector6d& xdot,
             double spindle_rpm, double spindle_accel) {
            const ccs::SpindleState spindle{spindle_rpm * 2.0 * std::numbers::pi / 60.0,
                                            spindle_accel};
            ccs::PkmData data;
            ccs::evaluate(mc, x, xdot, spindle, data);
            const ccs::PkmKinematics& k = data.kin;
            py::dict d;
            d["M"] = data.M;
            d["h"] = data.h;
            d["g"] = data.g;
            d["tau_gyro"] = data.tau_gyro;
            d["J"] = k.J;
            d["Jinv"] = k.Jinv;
            d["q_a"] = k.q_a;
            d["qdot_a"] = k.qdot_a;
            d["reach_margin"] = k.reach_margin;
            d["sigma_min"] = k.sigma_min;
            d["singularity"] = std::string(ccs::to_string(k.status));
            d["kinetic_energy"] = data.kinetic_energy;
            d["potential_energy"] = data.potential_energy;
            return d;
          },
          py::arg("x"), py::arg("xdot"), py::arg("spindle_rpm") = 0.0,
          py::arg("spindle_accel") = 0.0)
      .def(
          "forward_kinematics",
          [](const ccs::Machine& mc, const ccs::Vector6d& q_a, const ccs::Vector6d& x_guess) {
            const ccs::FkResult r = ccs::forward_kinematics(mc, q_a, x_guess);
            py::dict d;
            d["x"] = r.x;
            d["iterations"] = r.iterations;
            d["residual_length"] = r.residual_length;
            d["residual_angle"] = r.residual_angle;
            return d;
          },
          py::arg("q_a"), py::arg("x_guess"));

  // ---- simulation runs
  py::class_<ccs::SimulationResult, std::shared_ptr<ccs::SimulationResult>>(m, "Run")
      .def_property_readonly(
          "status", [](const ccs::SimulationResult& r) { return ccs::to_string(r.status); })
      .def_readonly("message", &ccs::SimulationResult::message)
      .def_readonly("duration_s", &ccs::SimulationResult::duration_s)
      .def_readonly("servo_rate_hz", &ccs::SimulationResult::servo_rate_hz)
      .def_readonly("max_contour_error_true", &ccs::SimulationResult::max_contour_error_true)
      .def_readonly("rms_contour_error_true", &ccs::SimulationResult::rms_contour_error_true)
      .def_readonly("max_contour_error_estimated",
                    &ccs::SimulationResult::max_contour_error_estimated)
      .def_readonly("max_lag_error", &ccs::SimulationResult::max_lag_error)
      .def_readonly("max_lag_error_true", &ccs::SimulationResult::max_lag_error_true)
      .def_readonly("peak_task_force", &ccs::SimulationResult::peak_task_force)
      .def_readonly("peak_task_torque", &ccs::SimulationResult::peak_task_torque)
      .def_readonly("saturated_ticks", &ccs::SimulationResult::saturated_ticks)
      .def_property_readonly("trace", [](py::object self) {
        return trace_dict(self.cast<const ccs::SimulationResult&>().trace, self);
      });

  // ---- designs
  py::class_<DesignSession, std::shared_ptr<DesignSession>>(m, "Design")
      .def_property_readonly("name", [](const DesignSession& s) { return s.spec.design_name; })
      .def_property_readonly("verdict", [](const DesignSession& s) { return s.design.verdict; })
      .def_property_readonly("meets_all", [](const DesignSession& s) { return s.design.meets_all; })
      .def_property_readonly("notes", [](const DesignSession& s) { return s.design.notes; })
      .def_property_readonly("domain",
                             [](const DesignSession& s) { return ccs::to_string(s.spec.domain); })
      .def_property_readonly("servo_rate_hz",
                             [](const DesignSession& s) { return s.spec.servo_rate_hz; })
      .def_property_readonly("spec_names",
                             [](const DesignSession& s) { return spec_names(s.spec); })
      .def_property_readonly("thresholds",
                             [](const DesignSession& s) {
                               VectorXd t(static_cast<Eigen::Index>(s.spec.specs.size()));
                               for (std::size_t k = 0; k < s.spec.specs.size(); ++k)
                                 t(static_cast<Eigen::Index>(k)) = s.spec.specs[k].max;
                               return t;
                             })
      .def_property_readonly("samples",
                             [](const DesignSession& s) {
                               py::list l;
                               const double T = 1.0 / s.spec.servo_rate_hz;
                               for (const auto& smp : s.design.samples) {
                                 py::dict d;
                                 d["name"] = smp.name;
                                 d["kind"] = ccs::to_string(smp.kind);
                                 d["K"] = ss_dict(smp.K, 0.0);
                                 d["K_discrete"] = ss_dict(smp.K_discrete, T);
                                 d["values"] = smp.values;
                                 d["continuous"] = smp.continuous;
                                 d["sampled"] = smp.sampled;
                                 d["meets"] = smp.meets;
                                 d["usable"] = smp.usable;
                                 d["generated"] = smp.generated;
                                 d["stable"] = smp.loop.internally_stable;
                                 d["sampled_stable"] = smp.sampled_stable;
                                 d["message"] = smp.message;
                                 l.append(d);
                               }
                               return l;
                             })
      .def_property_readonly("lambda_",
                             [](const DesignSession& s) { return s.design.combined.lambda; })
      .def_property_readonly("lp",
                             [](const DesignSession& s) {
                               py::dict d;
                               d["status"] = std::string(ccs::to_string(s.design.lp.status));
                               d["lambda"] = s.design.lp.lambda;
                               d["worst_normalized"] = s.design.lp.worst_normalized;
                               d["certificate_bound"] = s.design.lp.certificate_bound;
                               d["message"] = s.design.lp.message;
                               return d;
                             })
      .def_property_readonly(
          "has_kstar",
          [](const DesignSession& s) { return s.design.combined.K_star_discrete.D.size() > 0; })
      .def_property_readonly(
          "kstar", [](const DesignSession& s) { return ss_dict(s.design.combined.K_star, 0.0); })
      .def_property_readonly("kstar_discrete",
                             [](const DesignSession& s) {
                               return ss_dict(s.design.combined.K_star_discrete,
                                              s.design.combined.sample_time);
                             })
      .def_property_readonly("exact",
                             [](const DesignSession& s) { return s.design.combined.exact; })
      .def_property_readonly("sampled",
                             [](const DesignSession& s) { return s.design.combined.sampled; })
      .def_property_readonly("meets",
                             [](const DesignSession& s) { return s.design.combined.meets; })
      .def_property_readonly("sampled_meets",
                             [](const DesignSession& s) { return s.design.combined.sampled_meets; })
      .def_property_readonly("structured_gain",
                             [](const DesignSession& s) -> py::object {
                               if (!s.design.structured || s.design.structured->K.size() == 0)
                                 return py::none();
                               return py::cast(s.design.structured->K);
                             })
      .def_property_readonly("written_files", [](const DesignSession& s) { return s.written; })
      .def("design_json",
           [](const DesignSession& s) {
             return ccs::design_json(s.spec, s.design, CCS_VERSION,
                                     s.verification ? &*s.verification : nullptr);
           })
      .def("report_markdown",
           [](const DesignSession& s) {
             ccs::OutputOptions o;
             o.figures = false;
             o.tool_version = CCS_VERSION;
             return ccs::report_markdown(s.spec, s.design, o, {},
                                         s.verification ? &*s.verification : nullptr);
           })
      .def_property_readonly(
          "verified",
          [](const DesignSession& s) -> py::object {
            if (!s.verification) return py::none();
            // As the CLI's exit code: a campaign with min_pass_rate gates too.
            const auto& c = s.verification->campaign;
            return py::cast(s.verification->passed && (!c || c->meets_min_pass_rate));
          })
      .def_property_readonly("campaign",
                             [](const DesignSession& s) -> py::object {
                               if (!s.verification || !s.verification->campaign) return py::none();
                               const ccs::CampaignResult& c = *s.verification->campaign;
                               py::dict d;
                               d["draws"] = c.draws.size();
                               d["passed"] = c.passed;
                               d["pass_rate_interval"] =
                                   py::make_tuple(c.pass_rate.lower, c.pass_rate.upper);
                               d["meets_min_pass_rate"] = c.meets_min_pass_rate;
                               d["message"] = c.message;
                               py::list contour, lag;
                               for (const auto& dr : c.draws) {
                                 contour.append(dr.max_contour_error_true);
                                 lag.append(dr.max_lag_error_true);
                               }
                               d["max_contour_error_true"] = contour;
                               d["max_lag_error_true"] = lag;
                               return d;
                             })
      .def_property_readonly("verification_message",
                             [](const DesignSession& s) -> py::object {
                               if (!s.verification) return py::none();
                               return py::cast(s.verification->message);
                             })
      .def_property_readonly("verification_limits",
                             [](const DesignSession& s) -> py::object {
                               if (!s.verification) return py::none();
                               return limits_list(s.verification->limits);
                             })
      .def_property_readonly(
          "verification_run", [](std::shared_ptr<DesignSession> s) -> py::object {
            if (!s->verification) return py::none();
            // Aliasing: the Run views into the session, which it keeps alive.
            return py::cast(std::shared_ptr<ccs::SimulationResult>(s, &s->verification->kstar));
          });

  m.def(
      "_synthesize",
      [](const std::string& text, const std::string& name, bool is_path, bool verify,
         const std::string& output_dir, bool figures, int campaign) {
        auto s = std::make_shared<DesignSession>();
        {
          py::gil_scoped_release release;
          s->spec = load(text, name, is_path);
          if (campaign > 0) {  // as synthesize --campaign N
            if (!verify)
              throw ccs::InputError("campaign= runs after the verification: not with verify=False");
            try {
              ccs::set_campaign_draws(s->spec, campaign);
            } catch (const ccs::InputError& e) {
              throw ccs::InputError(std::string("campaign=: ") + e.what());
            }
          }
          ccs::validate_design_inputs(s->spec);
          if (!output_dir.empty()) ccs::check_output_directory(output_dir);
          s->design = ccs::run_design(s->spec);
          if (verify && s->spec.verification)
            s->verification = ccs::verify_design(s->spec, s->design);
          if (s->verification && ccs::campaign_follows(s->spec, *s->verification))
            s->verification->campaign = ccs::run_campaign(s->spec, s->design);
          if (!output_dir.empty()) {
            ccs::OutputOptions o;
            o.directory = output_dir;
            o.figures = figures && s->spec.figures;
            o.tool_version = CCS_VERSION;
            o.command_line = "ccsynth.synthesize(...)";
            s->written = ccs::write_design_outputs(s->spec, s->design, o,
                                                   s->verification ? &*s->verification : nullptr)
                             .files;
          }
        }
        return s;
      },
      py::arg("text"), py::arg("name"), py::arg("is_path"), py::arg("verify"),
      py::arg("output_dir"), py::arg("figures"), py::arg("campaign"));

  m.def(
      "_simulate",
      [](const std::string& text, const std::string& name, bool is_path,
         const std::optional<MatrixXd>& gain, const std::shared_ptr<DesignSession>& design,
         double duration_s, std::size_t machine) {
        std::shared_ptr<ccs::SimulationResult> r;
        ccs::SpecFile spec = design && text.empty() ? design->spec : load(text, name, is_path);
        ccs::DiscreteController law;
        if (gain) {
          if (gain->rows() != 3 || gain->cols() != 6)
            throw ccs::InputError(fmt::format(
                "simulate: gain must be 3 x 6 ([K_p K_d] in the Frenet frame), found {} x {}",
                gain->rows(), gain->cols()));
          law = ccs::DiscreteController::static_gain(ccs::Matrix36d(*gain));
        } else if (design) {
          if (design->design.combined.K_star_discrete.D.size() == 0)
            throw ccs::InputError(
                "simulate: the design has no K* (no sample stabilizes the plant)");
          law = ccs::DiscreteController::from_state_space(design->design.combined.K_star_discrete,
                                                          design->design.combined.sample_time);
        } else {
          throw ccs::InputError("simulate: give a gain or a design");
        }
        {
          py::gil_scoped_release release;
          r = std::make_shared<ccs::SimulationResult>(
              ccs::simulate_design_path(spec, law, duration_s, machine));
        }
        return r;
      },
      py::arg("text"), py::arg("name"), py::arg("is_path"), py::arg("gain"), py::arg("design"),
      py::arg("duration_s"), py::arg("machine"));
}

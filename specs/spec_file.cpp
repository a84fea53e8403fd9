#include "specs/spec_file.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "plant_models/errors.h"
#include "specs/machine_table.h"
#include "specs/toml_util.h"

namespace ccs {

using toml_util::Where;

const char* to_string(ControllerKind k) {
  switch (k) {
    case ControllerKind::kGain:
      return "gain";
    case ControllerKind::kLqr:
      return "lqr";
    case ControllerKind::kLqg:
      return "lqg";
    case ControllerKind::kStateSpace:
      return "state_space";
  }
  return "?";
}

const char* to_string(DesignDomain d) {
  return d == DesignDomain::kSampled ? "sampled" : "continuous";
}

const char* to_string(MeasureKind k) {
  switch (k) {
    case MeasureKind::kH2:
      return "h2";
    case MeasureKind::kHinf:
      return "hinf";
    case MeasureKind::kStepPeak:
      return "step_peak";
    case MeasureKind::kPeakToPeak:
      return "peak_to_peak";
    case MeasureKind::kRobust:
      return "robust";
  }
  return "?";
}

namespace {

const toml::node& require_node(const toml::table& t, std::string_view key, const Where& w) {
  const toml::node* n = t.get(key);
  if (!n) toml_util::fail(&t, w.child(key), "required key is missing");
  return *n;
}

void parse_design(const toml::table& root, const Where& w, SpecFile& s) {
  const toml::table* d = toml_util::get_table(root, "design", w, true);
  const Where dw = w.child("design");
  toml_util::check_known_keys(*d, dw, {"name", "servo_rate_hz", "description", "domain"});
  s.design_name = toml_util::get_string(*d, "name", dw);
  // The name becomes the default output folder out/<name>: it must be one plain path component.
  const std::string& nm = s.design_name;
  const bool control = std::any_of(nm.begin(), nm.end(),
                                   [](char ch) { return static_cast<unsigned char>(ch) < 0x20; });
  if (nm.empty() || nm.size() > 128 || nm.find_first_of("/\\") != std::string::npos ||
      nm[0] == '.' || control)
    toml_util::fail(d->get("name"), dw.child("name"),
                    "must be a plain name of 1 to 128 characters without slashes, control "
                    "characters or a leading '.' (it names the output folder out/<name>)");
  s.servo_rate_hz = toml_util::get_positive(*d, "servo_rate_hz", dw);
  // The servo period 1/rate must be a normal, finite time; beyond these bounds it is a typo.
  if (!(s.servo_rate_hz >= 1e-3 && s.servo_rate_hz <= 1e9))
    toml_util::fail(d->get("servo_rate_hz"), dw.child("servo_rate_hz"),
                    fmt::format("must be between 1e-3 Hz and 1e9 Hz, found {}", s.servo_rate_hz));
  s.description = toml_util::get_string_or(*d, "description", dw, "");
  const std::string domain = toml_util::get_string_or(*d, "domain", dw, "continuous");
  if (domain == "continuous")
    s.domain = DesignDomain::kContinuous;
  else if (domain == "sampled")
    s.domain = DesignDomain::kSampled;
  else
    toml_util::fail(d->get("domain"), dw.child("domain"),
                    fmt::format("unknown domain '{}' (known: continuous, sampled)", domain));
}

std::vector<std::string> names_of(const toml::table& t, std::string_view key, const Where& w) {
  return toml_util::as_string_list(require_node(t, key, w), w.child(key));
}

void parse_plant(const toml::table& root, const Where& w, SpecFile& s) {
  const toml::table* p = toml_util::get_table(root, "plant", w, true);
  const Where pw = w.child("plant");
  const std::string kind = toml_util::get_string(*p, "kind", pw);
  if (kind == "frenet_error" || kind == "pkm_linearized") {
    if (kind == "frenet_error") {
      toml_util::check_known_keys(*p, pw, {"kind", "m_eff", "noise_eps", "noise_eps_dot"});
    } else {
      toml_util::check_known_keys(
          *p, pw, {"kind", "m_eff", "noise_eps", "noise_eps_dot", "linearize_at_s", "mass_scale"});
      const toml::node* t = p->get("linearize_at_s");
      if (!t)
        toml_util::fail(p, pw.child("linearize_at_s"),
                        "required key is missing (reference times, s)");
      const Eigen::VectorXd ts = toml_util::as_vector(*t, pw.child("linearize_at_s"));
      if (ts.size() == 0)
        toml_util::fail(t, pw.child("linearize_at_s"), "must list at least one time");
      for (Eigen::Index i = 0; i < ts.size(); ++i) {
        if (ts(i) < 0.0)
          toml_util::fail(t, pw.child("linearize_at_s").index(static_cast<std::size_t>(i)),
                          "must be >= 0 s");
        s.linearize_at_s.push_back(ts(i));
      }
      s.linearize_mass_scale = toml_util::get_positive_or(*p, "mass_scale", pw, 1.0);
    }
    s.frenet.m_eff = toml_util::get_positive(*p, "m_eff", pw);
    s.frenet.noise_eps =
        p->get("noise_eps") ? toml_util::get_nonnegative(*p, "noise_eps", pw) : 0.0;
    s.frenet.noise_eps_dot =
        p->get("noise_eps_dot") ? toml_util::get_nonnegative(*p, "noise_eps_dot", pw) : 0.0;
    s.plant = frenet_error_plant(s.frenet);
    if (kind == "pkm_linearized") s.plant.kind = kind;
    return;
  }
  if (kind != "state_space")
    toml_util::fail(
        p->get("kind"), pw.child("kind"),
        fmt::format("unknown plant kind '{}' (known: frenet_error, pkm_linearized, state_space)",
                    kind));
  toml_util::check_known_keys(*p, pw,
                              {"kind", "A", "B_w", "B_u", "C_z", "D_zw", "D_zu", "C_y", "D_yw",
                               "D_yu", "w", "u", "z", "y", "z_units"});
  GeneralizedPlant& g = s.plant;
  g.kind = "state_space";
  g.w_names = names_of(*p, "w", pw);
  g.u_names = names_of(*p, "u", pw);
  g.z_names = names_of(*p, "z", pw);
  g.y_names = names_of(*p, "y", pw);
  const auto nw = static_cast<Eigen::Index>(g.w_names.size());
  const auto nu = static_cast<Eigen::Index>(g.u_names.size());
  const auto nz = static_cast<Eigen::Index>(g.z_names.size());
  const auto ny = static_cast<Eigen::Index>(g.y_names.size());
  g.A = toml_util::as_matrix(require_node(*p, "A", pw), pw.child("A"));
  const auto nx = g.A.rows();
  if (g.A.cols() != nx)
    toml_util::fail(p->get("A"), pw.child("A"),
                    fmt::format("A must be square but is {} x {}", g.A.rows(), g.A.cols()));
  auto block = [&](const char* key, Eigen::Index r, Eigen::Index c, bool required) {
    const toml::node* n = p->get(key);
    if (!n) {
      if (required) toml_util::fail(p, pw.child(key), "required key is missing");
      return Eigen::MatrixXd::Zero(r, c).eval();
    }
    return toml_util::as_matrix(*n, pw.child(key), r, c);
  };
  g.B_w = block("B_w", nx, nw, true);
  g.B_u = block("B_u", nx, nu, true);
  g.C_z = block("C_z", nz, nx, true);
  g.D_zw = block("D_zw", nz, nw, false);
  g.D_zu = block("D_zu", nz, nu, false);
  g.C_y = block("C_y", ny, nx, true);
  g.D_yw = block("D_yw", ny, nw, false);
  g.D_yu = block("D_yu", ny, nu, false);
  if (p->get("z_units")) g.z_units = names_of(*p, "z_units", pw);
  try {
    g.validate();
  } catch (const InputError& e) {
    toml_util::fail(p, pw, e.what());
  }
}

Eigen::MatrixXd weight(const toml::node& n, const Where& w, Eigen::Index size, const char* what) {
  Eigen::MatrixXd m;
  const toml::array* arr = n.as_array();
  if (arr && !arr->empty() && arr->get(0)->is_number()) {
    const Eigen::VectorXd d = toml_util::as_vector(n, w);
    if (d.size() != size)
      toml_util::fail(
          &n, w,
          fmt::format("expected {} diagonal entries of {} but found {}", size, what, d.size()));
    m = d.asDiagonal();
  } else {
    m = toml_util::as_matrix(n, w, size, size);
  }
  if (!m.isApprox(m.transpose(), 1e-12) && (m - m.transpose()).norm() > 0.0)
    toml_util::fail(&n, w, fmt::format("{} must be symmetric", what));
  return 0.5 * (m + m.transpose());
}

void parse_controllers(const toml::table& root, const Where& w, SpecFile& s) {
  const toml::node* node = root.get("controllers");
  const Where cw = w.child("controllers");
  if (!node) toml_util::fail(&root, cw, "at least one [[controllers]] entry is required");
  const toml::array* arr = node->as_array();
  if (!arr || arr->empty() || !arr->is_array_of_tables())
    toml_util::fail(node, cw, "expected one or more [[controllers]] tables");
  std::set<std::string> names;
  const GeneralizedPlant& g = s.plant;
  for (std::size_t i = 0; i < arr->size(); ++i) {
    const toml::table& t = *arr->get(i)->as_table();
    const Where iw = cw.index(i);
    toml_util::check_known_keys(t, iw, {"name", "gain", "lqr", "lqg", "state_space"});
    ControllerSpec c;
    c.key_path = iw.key_path;
    c.name = toml_util::get_string(t, "name", iw);
    if (c.name.empty()) toml_util::fail(t.get("name"), iw.child("name"), "must not be empty");
    if (!names.insert(c.name).second)
      toml_util::fail(t.get("name"), iw.child("name"),
                      fmt::format("controller name '{}' is used twice", c.name));
    const int given = (t.get("gain") ? 1 : 0) + (t.get("lqr") ? 1 : 0) + (t.get("lqg") ? 1 : 0) +
                      (t.get("state_space") ? 1 : 0);
    if (given != 1)
      toml_util::fail(&t, iw, "give exactly one of 'gain', 'lqr', 'lqg' or 'state_space'");
    if (const toml::node* gn = t.get("gain")) {
      c.kind = ControllerKind::kGain;
      c.gain = toml_util::as_matrix(*gn, iw.child("gain"), g.n_u(), g.n_y());
    } else if (t.get("lqr")) {
      c.kind = ControllerKind::kLqr;
      const toml::table* l = toml_util::get_table(t, "lqr", iw, true);
      const Where lw = iw.child("lqr");
      toml_util::check_known_keys(*l, lw, {"q", "r"});
      c.q = weight(require_node(*l, "q", lw), lw.child("q"), g.n_x(), "Q");
      c.r = weight(require_node(*l, "r", lw), lw.child("r"), g.n_u(), "R");
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eq(c.q);
      if (eq.eigenvalues().minCoeff() <
          -1e-12 * std::max(1.0, eq.eigenvalues().cwiseAbs().maxCoeff()))
        toml_util::fail(l->get("q"), lw.child("q"),
                        fmt::format("Q must be positive semidefinite (smallest eigenvalue {:.6g})",
                                    eq.eigenvalues().minCoeff()));
      Eigen::LLT<Eigen::MatrixXd> llt(c.r);
      if (llt.info() != Eigen::Success)
        toml_util::fail(l->get("r"), lw.child("r"), "R must be positive definite");
      Eigen::FullPivLU<Eigen::MatrixXd> cy(g.C_y);
      if (g.C_y.rows() != g.C_y.cols() || !cy.isInvertible() || !g.D_yu.isZero(0.0))
        toml_util::fail(
            l, lw,
            "an LQR sample needs full-state measurement: C_y square and invertible, D_yu = 0");
    } else if (t.get("lqg")) {
      c.kind = ControllerKind::kLqg;
      const toml::table* l = toml_util::get_table(t, "lqg", iw, true);
      const Where lw = iw.child("lqg");
      toml_util::check_known_keys(*l, lw, {"q", "r", "w", "v"});
      c.q = weight(require_node(*l, "q", lw), lw.child("q"), g.n_x(), "Q");
      c.r = weight(require_node(*l, "r", lw), lw.child("r"), g.n_u(), "R");
      c.w_noise = l->get("w") ? weight(*l->get("w"), lw.child("w"), g.n_w(), "W")
                              : Eigen::MatrixXd::Identity(g.n_w(), g.n_w());
      c.v_noise = weight(require_node(*l, "v", lw), lw.child("v"), g.n_y(), "V");
      const auto psd = [&](const Eigen::MatrixXd& m, const char* key, const char* what) {
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> e(m);
        if (e.eigenvalues().minCoeff() <
            -1e-12 * std::max(1.0, e.eigenvalues().cwiseAbs().maxCoeff()))
          toml_util::fail(
              l->get(key), lw.child(key),
              fmt::format("{} must be positive semidefinite (smallest eigenvalue {:.6g})", what,
                          e.eigenvalues().minCoeff()));
      };
      psd(c.q, "q", "Q");
      if (l->get("w")) psd(c.w_noise, "w", "W");
      if (Eigen::LLT<Eigen::MatrixXd>(c.r).info() != Eigen::Success)
        toml_util::fail(l->get("r"), lw.child("r"), "R must be positive definite");
      if (Eigen::LLT<Eigen::MatrixXd>(c.v_noise).info() != Eigen::Success)
        toml_util::fail(l->get("v"), lw.child("v"),
                        "V (the measurement-noise intensity) must be positive definite");
    } else {
      c.kind = ControllerKind::kStateSpace;
      const toml::table* ss = toml_util::get_table(t, "state_space", iw, true);
      const Where sw = iw.child("state_space");
      toml_util::check_known_keys(*ss, sw, {"A", "B", "C", "D"});
      c.dynamic.A = toml_util::as_matrix(require_node(*ss, "A", sw), sw.child("A"));
      const auto nk = c.dynamic.A.rows();
      if (c.dynamic.A.cols() != nk)
        toml_util::fail(ss->get("A"), sw.child("A"), "A must be square");
      c.dynamic.B = toml_util::as_matrix(require_node(*ss, "B", sw), sw.child("B"), nk, g.n_y());
      c.dynamic.C = toml_util::as_matrix(require_node(*ss, "C", sw), sw.child("C"), g.n_u(), nk);
      c.dynamic.D = ss->get("D")
                        ? toml_util::as_matrix(*ss->get("D"), sw.child("D"), g.n_u(), g.n_y())
                        : Eigen::MatrixXd::Zero(g.n_u(), g.n_y());
    }
    s.controllers.push_back(std::move(c));
  }
}

std::vector<int> channels(const toml::table& t, std::string_view key, const Where& w,
                          const std::vector<std::string>& known, const char* what,
                          std::vector<std::string>& names_out) {
  const toml::node& n = require_node(t, key, w);
  names_out = toml_util::as_string_list(n, w.child(key));
  if (names_out.empty()) toml_util::fail(&n, w.child(key), "must list at least one channel");
  std::vector<int> idx;
  std::set<std::string> seen;
  for (std::size_t i = 0; i < names_out.size(); ++i) {
    const int k = channel_index(known, names_out[i]);
    if (k < 0) {
      std::string list;
      for (const auto& s : known) list += (list.empty() ? "" : ", ") + s;
      toml_util::fail(
          n.as_array()->get(i), w.child(key).index(i),
          fmt::format("unknown {} channel '{}' (the plant has: {})", what, names_out[i], list));
    }
    if (!seen.insert(names_out[i]).second)
      toml_util::fail(n.as_array()->get(i), w.child(key).index(i),
                      fmt::format("channel '{}' is listed twice", names_out[i]));
    idx.push_back(k);
  }
  return idx;
}

void parse_specs(const toml::table& root, const Where& w, SpecFile& s) {
  const toml::node* node = root.get("specs");
  const Where sw = w.child("specs");
  if (!node) toml_util::fail(&root, sw, "at least one [[specs]] entry is required");
  const toml::array* arr = node->as_array();
  if (!arr || arr->empty() || !arr->is_array_of_tables())
    toml_util::fail(node, sw, "expected one or more [[specs]] tables");
  std::set<std::string> names;
  const GeneralizedPlant& g = s.plant;
  for (std::size_t i = 0; i < arr->size(); ++i) {
    const toml::table& t = *arr->get(i)->as_table();
    const Where iw = sw.index(i);
    MeasureSpec m;
    m.key_path = iw.key_path;
    m.name = toml_util::get_string(t, "name", iw);
    if (m.name.empty()) toml_util::fail(t.get("name"), iw.child("name"), "must not be empty");
    if (!names.insert(m.name).second)
      toml_util::fail(t.get("name"), iw.child("name"),
                      fmt::format("spec name '{}' is used twice", m.name));
    const std::string measure = toml_util::get_string(t, "measure", iw);
    if (measure == "h2")
      m.measure = MeasureKind::kH2;
    else if (measure == "hinf")
      m.measure = MeasureKind::kHinf;
    else if (measure == "step_peak")
      m.measure = MeasureKind::kStepPeak;
    else if (measure == "peak_to_peak")
      m.measure = MeasureKind::kPeakToPeak;
    else if (measure == "robust")
      m.measure = MeasureKind::kRobust;
    else
      toml_util::fail(
          t.get("measure"), iw.child("measure"),
          fmt::format("unknown measure '{}' (known: h2, hinf, step_peak, peak_to_peak, robust)",
                      measure));
    if (m.measure == MeasureKind::kRobust) {
      toml_util::check_known_keys(t, iw,
                                  {"name", "measure", "inputs", "effort_outputs", "error_outputs",
                                   "delta_D", "delta_x", "max", "unit"});
      m.effort_outputs = channels(t, "effort_outputs", iw, g.z_names, "z", m.effort_output_names);
      m.error_outputs = channels(t, "error_outputs", iw, g.z_names, "z", m.error_output_names);
      m.delta_D = toml_util::get_nonnegative(t, "delta_D", iw);
      m.delta_x = toml_util::get_nonnegative(t, "delta_x", iw);
    } else {
      toml_util::check_known_keys(
          t, iw, {"name", "measure", "inputs", "outputs", "max", "unit", "input_scale"});
      m.outputs = channels(t, "outputs", iw, g.z_names, "z", m.output_names);
    }
    m.inputs = channels(t, "inputs", iw, g.w_names, "w", m.input_names);
    m.max = toml_util::get_nonnegative(t, "max", iw);
    if (m.max == 0.0)
      toml_util::fail(t.get("max"), iw.child("max"),
                      "must be > 0 (specs are normalized by their threshold)");
    m.unit = toml_util::get_string_or(t, "unit", iw, "");
    if (const toml::node* sc = t.get("input_scale")) {
      if (m.measure != MeasureKind::kStepPeak)
        toml_util::fail(sc, iw.child("input_scale"),
                        "only the step_peak measure takes input_scale");
      m.input_scale = toml_util::as_vector(*sc, iw.child("input_scale"));
      if (m.input_scale.size() != static_cast<Eigen::Index>(m.inputs.size()))
        toml_util::fail(sc, iw.child("input_scale"),
                        fmt::format("expected {} entries (one per input) but found {}",
                                    m.inputs.size(), m.input_scale.size()));
    } else {
      m.input_scale = Eigen::VectorXd::Ones(static_cast<Eigen::Index>(m.inputs.size()));
    }
    s.specs.push_back(std::move(m));
  }
}

}  // namespace

struct SpecSource {
  toml::table root;
};

namespace {

// The node at `key_path` ("specs[2].max", "controllers[0].lqr": table keys joined by '.', array
// indices in brackets) or, if it is not in the file (a default), its deepest parent that is:
// the deepest node on the path that toml++ gave a source position. Null if there is none.
const toml::node* located_node(const toml::table& root, std::string_view key_path) {
  const toml::node* found = nullptr;
  const toml::node* node = &root;
  std::size_t i = 0;
  while (i < key_path.size()) {
    if (key_path[i] == '[') {
      const std::size_t close = key_path.find(']', i);
      const toml::array* a = node->as_array();
      if (close == std::string_view::npos || a == nullptr) break;
      std::size_t index = 0;
      const char* digits_end = key_path.data() + close;
      const auto [end, ec] = std::from_chars(key_path.data() + i + 1, digits_end, index);
      if (ec != std::errc() || end != digits_end || index >= a->size()) break;
      node = a->get(index);
      i = close + 1;
    } else {
      if (key_path[i] == '.') ++i;
      const std::size_t end = std::min(key_path.find_first_of(".[", i), key_path.size());
      const toml::table* t = node->as_table();
      node = t == nullptr ? nullptr : t->get(key_path.substr(i, end - i));
      if (node == nullptr) break;
      i = end;
    }
    if (node->source().begin) found = node;
  }
  return found;
}

}  // namespace

std::string SpecFile::where(const std::string& key_path) const {
  if (source != nullptr)
    if (const toml::node* node = located_node(source->root, key_path))
      return fmt::format("{}:{}:{}: {}", path, node->source().begin.line,
                         node->source().begin.column, key_path);
  return fmt::format("{}: {}", path, key_path);
}

SpecFile parse_spec(const std::string& text, const std::string& path) {
  auto source = std::make_shared<SpecSource>();
  toml::table& root = source->root;
  toml_util::check_toml_text(text, path);  // what toml++ 3.3.0 cannot read without UB
  try {
    root = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    throw InputError(fmt::format("{}:{}:{}: TOML syntax error: {}", path, e.source().begin.line,
                                 e.source().begin.column, e.description()));
  }
  const Where w{path, ""};
  toml_util::check_known_keys(root, w,
                              {"design", "plant", "controllers", "specs", "lp", "samples",
                               "structured", "outputs", "machine", "verification", "campaign"});
  SpecFile s;
  s.path = path;
  s.text = text;
  s.source = source;
  parse_design(root, w, s);
  parse_plant(root, w, s);
  parse_controllers(root, w, s);
  parse_specs(root, w, s);
  if (const toml::table* lp = toml_util::get_table(root, "lp", w, false)) {
    const Where lw = w.child("lp");
    toml_util::check_known_keys(*lp, lw, {"objective", "tie_break", "exact_lambda"});
    s.exact_lambda = toml_util::get_bool_or(*lp, "exact_lambda", lw, false);
    const std::string tb = toml_util::get_string_or(*lp, "tie_break", lw, "leximin");
    if (tb == "leximin")
      s.tie_break = LpTieBreakName::kLeximin;
    else if (tb == "none")
      s.tie_break = LpTieBreakName::kNone;
    else
      toml_util::fail(lp->get("tie_break"), lw.child("tie_break"),
                      fmt::format("unknown tie_break '{}' (known: leximin, none)", tb));
    const std::string obj = toml_util::get_string_or(*lp, "objective", lw, "max_margin");
    if (obj == "max_margin")
      s.objective = LpObjectiveName::kMaxMargin;
    else if (obj == "feasibility")
      s.objective = LpObjectiveName::kFeasibility;
    else
      toml_util::fail(lp->get("objective"), lw.child("objective"),
                      fmt::format("unknown objective '{}' (known: max_margin, feasibility)", obj));
  }
  if (const toml::table* smp = toml_util::get_table(root, "samples", w, false)) {
    const Where sw = w.child("samples");
    toml_util::check_known_keys(*smp, sw, {"generate", "budget", "target_margin", "evaluations"});
    auto& g = s.generation;
    g.enabled = toml_util::get_bool_or(*smp, "generate", sw, false);
    const long long budget = toml_util::get_integer_or(*smp, "budget", sw, g.budget);
    if (budget < 1 || budget > 50)
      toml_util::fail(smp->get("budget"), sw.child("budget"),
                      fmt::format("must be an integer in [1, 50]; found {}", budget));
    g.budget = static_cast<int>(budget);
    const long long evals = toml_util::get_integer_or(*smp, "evaluations", sw, g.evaluations);
    if (evals < 10 || evals > 100000)
      toml_util::fail(smp->get("evaluations"), sw.child("evaluations"),
                      fmt::format("must be an integer in [10, 100000]; found {}", evals));
    g.evaluations = static_cast<int>(evals);
    g.target_margin = toml_util::get_double_or(*smp, "target_margin", sw, g.target_margin);
    if (!(g.target_margin >= 0.0 && g.target_margin < 1.0))
      toml_util::fail(smp->get("target_margin"), sw.child("target_margin"),
                      fmt::format("must be in [0, 1) (a fraction of each threshold); found {}",
                                  g.target_margin));
  }
  if (const toml::table* st = toml_util::get_table(root, "structured", w, false)) {
    const Where sw = w.child("structured");
    toml_util::check_known_keys(*st, sw, {"form", "evaluations"});
    auto& g = s.structured;
    g.enabled = true;
    const std::string form = toml_util::get_string(*st, "form", sw);
    if (form == "diagonal_pd")
      g.diagonal_pd = true;
    else if (form != "static")
      toml_util::fail(st->get("form"), sw.child("form"),
                      fmt::format("unknown form '{}' (known: static, diagonal_pd)", form));
    if (g.diagonal_pd && s.plant.n_y() != 2 * s.plant.n_u())
      toml_util::fail(st->get("form"), sw.child("form"),
                      fmt::format("diagonal_pd needs y = [e; e_dot] with 2 n_u = {} measured "
                                  "outputs; this plant has {}",
                                  2 * s.plant.n_u(), s.plant.n_y()));
    const long long evals = toml_util::get_integer_or(*st, "evaluations", sw, g.evaluations);
    if (evals < 10 || evals > 100000)
      toml_util::fail(st->get("evaluations"), sw.child("evaluations"),
                      fmt::format("must be an integer in [10, 100000]; found {}", evals));
    g.evaluations = static_cast<int>(evals);
  }
  if (const toml::table* out = toml_util::get_table(root, "outputs", w, false)) {
    const Where ow = w.child("outputs");
    toml_util::check_known_keys(*out, ow, {"directory", "figures", "paper_comparison"});
    s.output_directory = toml_util::get_string_or(*out, "directory", ow, "");
    s.figures = toml_util::get_bool_or(*out, "figures", ow, true);
    s.paper_comparison = toml_util::get_bool_or(*out, "paper_comparison", ow, false);
    if (s.paper_comparison && (s.plant.kind != "frenet_error" || s.controllers.size() != 5))
      toml_util::fail(out->get("paper_comparison"), ow.child("paper_comparison"),
                      fmt::format("the comparison with the paper's Table III needs the "
                                  "frenet_error plant and exactly the five Table II samples "
                                  "K1..K5 in order; this spec has a {} plant and {} samples",
                                  s.plant.kind, s.controllers.size()));
  }
  if (const toml::table* m = toml_util::get_table(root, "machine", w, false)) {
    s.machine = machine_from_toml(*m, w.child("machine"));
    s.has_machine = true;
  }
  if (const toml::table* v = toml_util::get_table(root, "verification", w, false)) {
    if (s.plant.kind == "state_space")
      toml_util::fail(
          v, w.child("verification"),
          "nonlinear verification needs the 3-PPRS error plant (plant.kind = \"frenet_error\")");
    s.verification = verification_from_toml(*v, path);
  }
  if (const toml::table* c = toml_util::get_table(root, "campaign", w, false)) {
    if (!s.verification)
      toml_util::fail(c, w.child("campaign"),
                      "a Monte-Carlo campaign runs K* along the [verification] path; add a "
                      "[verification] table");
    s.campaign = campaign_from_toml(*c, path);
  }
  if (s.plant.kind == "pkm_linearized") {
    if (!s.verification)
      toml_util::fail(
          root.get("plant"), w.child("plant"),
          "plant.kind = \"pkm_linearized\" needs a [verification] table for the reference path");
    const double T = s.verification->make_path().duration();
    for (std::size_t i = 0; i < s.linearize_at_s.size(); ++i)
      if (s.linearize_at_s[i] > T)
        toml_util::fail(
            root.get("plant"), w.child("plant").child("linearize_at_s").index(i),
            fmt::format("{} s is after the end of the path ({} s)", s.linearize_at_s[i], T));
  }
  return s;
}

SpecFile load_spec_file(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw InputError(fmt::format("{}: is a directory, not a spec file", path));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open the spec file", path));
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_spec(ss.str(), path);
}

}  // namespace ccs

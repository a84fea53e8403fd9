// gains.h: K* for a C servo loop. C99 forbids zero-size arrays, so a static K* (order 0) has
// no state arrays and CCS_KSTAR_NX 0; ccs_kstar_step() is written for both cases.

#include <fmt/format.h>

#include <cmath>
#include <string_view>

#include "plant_models/errors.h"
#include "reports/report_util.h"
#include "reports/reports.h"

namespace ccs {

namespace {

using namespace reports_detail;

// Text from the spec (design and channel names, units, the spec path) as it may appear inside a
// C block comment of gains.h: printable ASCII only, so that no compiler reads it as anything but
// comment text. A "*/" would end the comment and a "/*" inside one warns (-Wcomment, an error
// under -Werror); "??" starts a C99 trigraph, and "??/" or a backslash before a line break
// splices lines (which can form "*/" from a '*' and a '/' on two lines); a raw newline would
// break the comment's layout. So a backslash is doubled, newline and tab are written as the two
// characters of their C escape, a '/' after a '*', a '*' after a '/' and the second '?' of "??"
// get a backslash in front, and every other byte outside 0x20-0x7e (controls, DEL, UTF-8 beyond
// ASCII) is written as the four characters of a hex escape ("\x" and two digits). Every caller
// puts the text between other characters, never at a line end or next to a '/' or '*'.
// gains.json keeps the names as they are.
std::string c_comment_text(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  char prev = '\0';  // the last character emitted
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\t') {
      out += "\\t";
    } else if (c < 0x20 || c > 0x7e) {
      out += fmt::format("\\x{:02x}", c);
    } else if ((c == '/' && prev == '*') || (c == '*' && prev == '/') ||
               (c == '?' && prev == '?')) {
      out += '\\';
      out += ch;
    } else {
      out += ch;
    }
    prev = out.back();
  }
  return out;
}

// Row-major initializer; every entry is a C double literal (%.17g never prints inf/nan here,
// they are rejected before).
std::string c_array(const char* name, const char* rows, const char* cols, const Eigen::MatrixXd& M,
                    const std::string& comment) {
  std::string s =
      fmt::format("/* {} */\nstatic const double {}[{} * {}] CCS_KSTAR_MAYBE_UNUSED = {{\n",
                  comment, name, rows, cols);
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    s += "   ";
    for (Eigen::Index k = 0; k < M.cols(); ++k) {
      std::string lit = fmt::format("{:.17g}", M(i, k));
      // "1" alone is an int literal: fine in a double initializer, but keep every number
      // visibly a double for readers who copy them.
      if (lit.find_first_of(".eE") == std::string::npos) lit += ".0";
      s += " " + lit + ",";
    }
    s += fmt::format("  /* row {} */\n", i);
  }
  s += "};\n\n";
  return s;
}

void check_finite(const Eigen::MatrixXd& M, const char* what) {
  if (!M.allFinite())
    throw NumericalError(fmt::format("gains_header: K* matrix {} has a non-finite entry", what));
}

std::string unit_list(const SpecFile& spec, const std::vector<std::string>& names) {
  std::string s;
  for (std::size_t i = 0; i < names.size(); ++i) {
    const std::string u = channel_unit(spec.plant, names[i]);
    s += fmt::format(" *   [{}] {} ({})\n", i, c_comment_text(names[i]),
                     u.empty() ? "unit not given" : c_comment_text(u));
  }
  return s;
}

}  // namespace

std::string gains_header(const SpecFile& spec, const DesignResult& result) {
  if (!has_kstar(result))
    throw InputError(
        "gains.h: the design has no combined controller K* (the pipeline stopped before the "
        "LP; see the verdict)");
  const CombinedResult& c = result.combined;
  const StateSpace& Kc = c.K_star;
  const StateSpace& Kd = c.K_star_discrete;
  // In the sampled domain K* is designed in discrete time and exported as designed; its
  // continuous counterpart (report only) need not have the same order and is not exported.
  const bool with_continuous = c.domain == DesignDomain::kContinuous;
  const Eigen::Index nx = Kd.n_states(), ny = Kd.n_inputs(), nu = Kd.n_outputs();
  if (with_continuous && (Kc.n_states() != nx || Kc.n_inputs() != ny || Kc.n_outputs() != nu))
    throw NumericalError(
        fmt::format("gains_header: the discrete K* is {} x {} with {} states but the continuous "
                    "one is {} x {} with {}",
                    Kd.n_outputs(), Kd.n_inputs(), Kd.n_states(), Kc.n_outputs(), Kc.n_inputs(),
                    Kc.n_states()));
  for (const auto& [M, name] : {std::pair{with_continuous ? &Kc.A : &Kd.A, "A"},
                                {with_continuous ? &Kc.B : &Kd.B, "B"},
                                {with_continuous ? &Kc.C : &Kd.C, "C"},
                                {with_continuous ? &Kc.D : &Kd.D, "D"},
                                {&Kd.A, "Ad"},
                                {&Kd.B, "Bd"},
                                {&Kd.C, "Cd"},
                                {&Kd.D, "Dd"}})
    check_finite(*M, name);
  if (!std::isfinite(c.sample_time) || c.sample_time <= 0.0)
    throw NumericalError(
        fmt::format("gains_header: sample time {} s is not positive", c.sample_time));

  const GeneralizedPlant& P = spec.plant;
  std::string h;
  h += fmt::format(
      "/* gains.h -- the convex-combination controller K* of design '{}'.\n"
      " * Generated by ccsynth (synthesize) from {}; do not edit, regenerate from the spec.\n"
      " *\n"
      " * Sign convention: u = K y (positive feedback, paper Eq. 47).\n",
      c_comment_text(spec.design_name), c_comment_text(spec.path));
  if (P.kind == "frenet_error")
    h += " * Plant: eps_ddot = -u + d (Eq. 40): u is the commanded correction acceleration in\n"
         " * the Frenet frame (t = lag, n = contour, b = binormal), applied with the sign above.\n";
  h += fmt::format(
      " *\n"
      " * Inputs y (CCS_KSTAR_NY = {}):\n{}"
      " * Outputs u (CCS_KSTAR_NU = {}):\n{}"
      " *\n"
      " * Discrete controller, {} ({} Hz, T = CCS_KSTAR_SAMPLE_TIME s):\n"
      " *   x[k+1] = Ad x[k] + Bd y[k],   u[k] = Cd x[k] + Dd y[k]\n"
      "{}"
      " * All arrays are row-major: M[i * cols + j] is row i, column j.\n",
      ny, unit_list(spec, P.y_names), nu, unit_list(spec, P.u_names),
      with_continuous ? "zero-order hold of the continuous K* at the servo rate"
                      : "designed in the sampled domain at the servo rate, exported as designed",
      fmt::format("{:.17g}", spec.servo_rate_hz),
      with_continuous
          ? " * Continuous realization (for reference): x_dot = A x + B y, u = C x + D y.\n"
          : " * There is no continuous realization: K* was designed on the sampled loop.\n");
  if (nx == 0)
    h += " * K* is a static gain (order 0): there is no controller state and u[k] = Dd y[k];\n"
         " * the state arrays are omitted (C99 has no zero-size arrays).\n";
  h += " */\n"
       "#ifndef CCS_KSTAR_GAINS_H\n"
       "#define CCS_KSTAR_GAINS_H\n\n"
       "#if defined(__GNUC__) || defined(__clang__)\n"
       "#define CCS_KSTAR_MAYBE_UNUSED __attribute__((unused))\n"
       "#else\n"
       "#define CCS_KSTAR_MAYBE_UNUSED\n"
       "#endif\n\n";
  h += fmt::format("#define CCS_KSTAR_NX {}\n#define CCS_KSTAR_NY {}\n#define CCS_KSTAR_NU {}\n",
                   nx, ny, nu);
  h += fmt::format("/* s */\n#define CCS_KSTAR_SAMPLE_TIME {:.17g}\n\n", c.sample_time);
  h += fmt::format(
      "/* s */\nstatic const double ccs_kstar_sample_time CCS_KSTAR_MAYBE_UNUSED = {:.17g};\n\n",
      c.sample_time);
  if (nx > 0) {
    h += c_array("ccs_kstar_Ad", "CCS_KSTAR_NX", "CCS_KSTAR_NX", Kd.A, "Ad: NX x NX");
    h += c_array("ccs_kstar_Bd", "CCS_KSTAR_NX", "CCS_KSTAR_NY", Kd.B, "Bd: NX x NY");
    h += c_array("ccs_kstar_Cd", "CCS_KSTAR_NU", "CCS_KSTAR_NX", Kd.C, "Cd: NU x NX");
  }
  h += c_array("ccs_kstar_Dd", "CCS_KSTAR_NU", "CCS_KSTAR_NY", Kd.D, "Dd: NU x NY");
  if (with_continuous && nx > 0) {
    h += c_array("ccs_kstar_A", "CCS_KSTAR_NX", "CCS_KSTAR_NX", Kc.A,
                 "A (continuous, 1/s): NX x NX");
    h += c_array("ccs_kstar_B", "CCS_KSTAR_NX", "CCS_KSTAR_NY", Kc.B, "B (continuous): NX x NY");
    h += c_array("ccs_kstar_C", "CCS_KSTAR_NU", "CCS_KSTAR_NX", Kc.C, "C (continuous): NU x NX");
  }
  if (with_continuous)
    h += c_array("ccs_kstar_D", "CCS_KSTAR_NU", "CCS_KSTAR_NY", Kc.D, "D (continuous): NU x NY");
  h += "/* One servo tick: reads y[NY], writes u[NU] and advances the state x[NX] in place\n"
       " * (x is ignored and may be 0 when NX is 0). Start from x = 0. */\n";
  if (nx > 0) {
    h += "static inline void ccs_kstar_step(double x[CCS_KSTAR_NX], const double y[CCS_KSTAR_NY],\n"
         "                                  double u[CCS_KSTAR_NU]) {\n"
         "  double x_next[CCS_KSTAR_NX];\n"
         "  int i, j;\n"
         "  for (i = 0; i < CCS_KSTAR_NU; ++i) {\n"
         "    double s = 0.0;\n"
         "    for (j = 0; j < CCS_KSTAR_NX; ++j) s += ccs_kstar_Cd[i * CCS_KSTAR_NX + j] * x[j];\n"
         "    for (j = 0; j < CCS_KSTAR_NY; ++j) s += ccs_kstar_Dd[i * CCS_KSTAR_NY + j] * y[j];\n"
         "    u[i] = s;\n"
         "  }\n"
         "  for (i = 0; i < CCS_KSTAR_NX; ++i) {\n"
         "    double s = 0.0;\n"
         "    for (j = 0; j < CCS_KSTAR_NX; ++j) s += ccs_kstar_Ad[i * CCS_KSTAR_NX + j] * x[j];\n"
         "    for (j = 0; j < CCS_KSTAR_NY; ++j) s += ccs_kstar_Bd[i * CCS_KSTAR_NY + j] * y[j];\n"
         "    x_next[i] = s;\n"
         "  }\n"
         "  for (i = 0; i < CCS_KSTAR_NX; ++i) x[i] = x_next[i];\n"
         "}\n\n";
  } else {
    h += "static inline void ccs_kstar_step(double *x, const double y[CCS_KSTAR_NY],\n"
         "                                  double u[CCS_KSTAR_NU]) {\n"
         "  int i, j;\n"
         "  (void)x;\n"
         "  for (i = 0; i < CCS_KSTAR_NU; ++i) {\n"
         "    double s = 0.0;\n"
         "    for (j = 0; j < CCS_KSTAR_NY; ++j) s += ccs_kstar_Dd[i * CCS_KSTAR_NY + j] * y[j];\n"
         "    u[i] = s;\n"
         "  }\n"
         "}\n\n";
  }
  if (result.structured && result.structured->K.size() > 0) {
    const StructuredResult& st = *result.structured;
    check_finite(st.K, "structured K");
    h += fmt::format(
        "/* The structured gain ([structured] form = \"{}\"), a second controller: static,\n"
        " * u[k] = K y[k] with the same y and u as K*, the same at the servo rate as in\n"
        " * continuous time. In the design's domain it {} (report.md). */\n",
        st.form, st.meets_all ? "meets every spec" : "does not meet every spec");
    h += c_array("ccs_structured_K", "CCS_KSTAR_NU", "CCS_KSTAR_NY", st.K, "K: NU x NY");
    h += "static inline void ccs_structured_step(const double y[CCS_KSTAR_NY],\n"
         "                                       double u[CCS_KSTAR_NU]) {\n"
         "  int i, j;\n"
         "  for (i = 0; i < CCS_KSTAR_NU; ++i) {\n"
         "    double s = 0.0;\n"
         "    for (j = 0; j < CCS_KSTAR_NY; ++j) s += ccs_structured_K[i * CCS_KSTAR_NY + j] * "
         "y[j];\n"
         "    u[i] = s;\n"
         "  }\n"
         "}\n\n";
  }
  h += "#endif /* CCS_KSTAR_GAINS_H */\n";
  return h;
}

}  // namespace ccs

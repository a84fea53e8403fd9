#pragma once
// Internal: the SVG figures of the report (PLplot, svg driver) and the step response they
// show. Not part of the public API; reports/reports.h is.

#include <Eigen/Core>
#include <cstddef>
#include <future>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "plant_models/state_space.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

namespace ccs::reports_detail {

/// Longest name (controller, spec, channel, unit) a figure shows, in characters (code points):
/// PLplot's text code crashes on strings of about a thousand characters, and a legend or tick
/// label longer than this is unreadable anyway. report.md and design.json keep the full names.
inline constexpr std::size_t kFigureNameMax = 60;
/// Longest composed text (title, axis label) a figure shows, in characters; it holds a few
/// names of at most kFigureNameMax each.
inline constexpr std::size_t kFigureTextMax = 240;

/// `name` as a figure shows it, for any bytes: well-formed UTF-8 is kept except control
/// characters (tab, newline and other white-space controls become a space, the rest '?'),
/// malformed or overlong sequences, surrogates and the noncharacters U+FFFE/U+FFFF, which SVG
/// (XML 1.0) cannot hold (each bad byte becomes '?'); then cut to `max_chars` code points,
/// ending in "..." when cut. A name that is empty or only spaces becomes "(unnamed)", so that a
/// legend entry stays visible. PLplot's escape character '#' is not escaped here: every text
/// is escaped once, where it is handed to PLplot.
[[nodiscard]] std::string figure_name(std::string_view name,
                                      std::size_t max_chars = kFigureNameMax);

/// A uniform time grid t_0 = 0 ... t_{n-1} = t_end (s) for step responses of the stable systems
/// given: t_end = 8 / (slowest decay rate), i.e. about eight time constants of the slowest
/// closed-loop pole, so every curve has settled. @throws InputError if n < 2 or no system has
/// a pole with negative real part (nothing to size the grid on).
[[nodiscard]] Eigen::VectorXd step_time_grid(const std::vector<const StateSpace*>& systems, int n);

/// Response of every output of `sys` to a step of `amplitude` on input `input`, from x(0) = 0,
/// on the uniform grid t (t(0) = 0): exact at the grid points, by the matrix exponential
/// [Phi Gamma; 0 I] = expm([A B; 0 0] dt) (the step is constant between samples).
/// Returns n_outputs x t.size(). @throws InputError for a bad input index or a non-uniform grid.
[[nodiscard]] Eigen::MatrixXd step_response(const StateSpace& sys, int input, double amplitude,
                                            const Eigen::VectorXd& t);

/// Index of the first spec whose outputs are all position channels (z unit "m"), skipping robust
/// specs; -1 if there is none.
[[nodiscard]] int first_position_spec(const SpecFile& spec);

/// While one is alive, the figures this thread draws are kept in memory, in the order drawn
/// (file name = the last component of the path the figure function was given, and the SVG
/// bytes), and nothing is written to disk. Captures nest; the innermost one collects.
class FigureCapture {
 public:
  FigureCapture();
  ~FigureCapture();
  FigureCapture(const FigureCapture&) = delete;
  FigureCapture& operator=(const FigureCapture&) = delete;
  void add(std::string name, std::string bytes);
  [[nodiscard]] std::vector<std::pair<std::string, std::string>>& figures() { return figures_; }

 private:
  FigureCapture* outer_;
  std::vector<std::pair<std::string, std::string>> figures_;
};

/// Does PLplot's one-time start-up (loading the svg driver and its tables, 1-3 ms) so that the
/// first figure does not wait for it: a 1 x 1 page drawn into memory and dropped. Thread-safe
/// (under the figures' PLplot mutex). @throws NumericalError if PLplot reports an error.
void warm_up_plplot();

/// One curve of the step figure: its legend label and PLplot colour, width and line style;
/// `under`: drawn before the others, as a band under them (K*).
struct StepCurve {
  std::string label;
  int colour = 1;
  double width = 1.0;
  int style = 1;
  bool under = false;
};

/// The step figure's data: its curves and their step responses, computed without PLplot (so on
/// any thread, beside other figures being drawn). spec_index < 0: no step figure (no position
/// spec, no usable sample).
struct StepFigureData {
  int spec_index = -1;  // the spec whose outputs are plotted (first_position_spec)
  std::vector<StepCurve> curves;
  std::size_t n_out = 0;  // outputs plotted (one panel each)
  bool paired = false;    // output i for a step on input i (else on the spec's first input)
  Eigen::VectorXd t;      // s, uniform from 0
  std::vector<std::vector<Eigen::VectorXd>> y;  // [output][curve], on t
};

/// The data write_figures' step figure shows, for `spec` and `result`.
/// @throws InputError or NumericalError as step_time_grid and step_response do.
[[nodiscard]] StepFigureData step_figure_data(const SpecFile& spec, const DesignResult& result);

/// Writes the figures into `directory` (which must exist) and returns their file names:
/// step_response.svg (every usable sample and K* on the first position spec's outputs, a unit
/// step on the matching input) and spec_values.svg (each controller's spec values divided by
/// the threshold; 1 = on the threshold). A figure without data (no position spec, no usable
/// sample) is skipped. @throws NumericalError if PLplot reports an error.
[[nodiscard]] std::vector<std::string> write_figures(const SpecFile& spec,
                                                     const DesignResult& result,
                                                     const std::string& directory);

/// The same with the step figure's data computed beforehand (step_figure_data of the same spec
/// and result).
[[nodiscard]] std::vector<std::string> write_figures(const SpecFile& spec,
                                                     const DesignResult& result,
                                                     const std::string& directory,
                                                     const StepFigureData& step);

/// The same with the step figure's data still being computed elsewhere: spec_values.svg is
/// drawn first, then step_response.svg once `step` is ready (the names in the order above).
/// @throws what step.get() rethrows, or NumericalError as above.
[[nodiscard]] std::vector<std::string> write_figures(
    const SpecFile& spec, const DesignResult& result, const std::string& directory,
    const std::shared_future<StepFigureData>& step);

/// servo_sweep.svg: K*'s sampled loop at the sweep's servo rates (synthesis/design.h,
/// kServoSweepFactors), its spectral radius and each spec's sampled value / threshold. Returns
/// "" when there is no K*. @throws NumericalError if PLplot reports an error.
[[nodiscard]] std::string write_servo_sweep_figure(const SpecFile& spec, const DesignResult& result,
                                                   const std::string& directory);

/// One curve of a line chart; y may hold NaN to break the line.
struct Series {
  std::string label;
  std::vector<double> x, y;
  bool markers = false;  // draw markers at the points instead of a line
};

/// One panel: axes labels carry the SI unit, scaled by a prefix chosen from the data.
struct ChartPanel {
  std::string title, x_label, x_unit, y_label, y_unit;
  std::vector<Series> series;
  bool log_y = false;
  std::vector<double> hlines;  // horizontal reference lines (a threshold: wide black), y units
};

/// One curve in 3-D (m), drawn in mm.
struct Curve3 {
  std::string label;
  std::vector<double> x, y, z;
  int style = 1;  // PLplot line style: 1 solid, 2 dashed, ...
};

/// Writes an SVG of the curves in 3-D to `path` (the tool path as in the paper's Fig. 6a,
/// PLplot plw3d/plline3, equal scales on the three axes, viewed from above at an angle).
/// @throws InputError for a curve without finite points; NumericalError if PLplot reports an
///         error.
void write_path_3d(const std::string& path, const std::string& title,
                   const std::vector<Curve3>& curves);

/// Writes an SVG of the panels stacked vertically to `path` (PLplot svg driver).
/// @throws InputError for a panel without data; NumericalError if PLplot reports an error.
void write_line_chart(const std::string& path, const std::vector<ChartPanel>& panels);

}  // namespace ccs::reports_detail

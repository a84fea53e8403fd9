// The report's figures, drawn with PLplot's svg driver. PLplot keeps global state (the current
// stream, the error handlers), so every figure is drawn under one mutex, from plinit to plend1.

#include "reports/figures.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <stdio_ext.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <string_view>
#include <unsupported/Eigen/MatrixFunctions>
#include <utility>
#include <vector>

#include "plant_models/errors.h"
#include "reports/report_util.h"
#include "reports/write_hook.h"
// Last: it redirects PLplot's names (plline, plbox, ...) to the loaded library.
#include "reports/plplot_names.h"

namespace ccs::reports_detail {

namespace {

std::mutex g_plplot_mutex;
std::string g_plplot_errors;  // guarded by g_plplot_mutex

// plabort() messages (non-fatal PLplot errors, e.g. bad window limits) are collected and turned
// into a NumericalError after the figure is closed, instead of being printed to stderr.
void on_plplot_abort(PLCHAR_VECTOR msg) {
  if (!g_plplot_errors.empty()) g_plplot_errors += "; ";
  g_plplot_errors += msg ? msg : "(no message)";
}

// Colour map 0: 0 background (white), 1 axes, grid and thresholds (black), 2..9 the samples'
// well-separated colours, 10 the grey of K*'s band in the step figure.
constexpr int kNumColours = 11;
constexpr int kNumSampleColours = 8;
constexpr PLINT kKStarBand = 10;
constexpr PLINT kThreshold = 1;  // black, wider than the grid: no sample or series has it
constexpr PLINT kRed[kNumColours] = {255, 0, 31, 255, 44, 214, 148, 140, 227, 23, 120};
constexpr PLINT kGreen[kNumColours] = {255, 0, 119, 127, 160, 39, 103, 86, 119, 190, 120};
constexpr PLINT kBlue[kNumColours] = {255, 0, 180, 14, 44, 40, 189, 75, 194, 207, 120};
// Every line is solid: PLplot draws a dashed line in software, one SVG element per dash (293 of
// the step figure's 397 elements were K*'s dots, and the dashes were 40 % of the three design
// figures' bytes), which the drawing thread formatted at the end of every run. K* is a wide grey
// band under the samples' lines instead (a sample it equals runs inside it), and a threshold a
// wide black line.
// Plain letters: "#" is PLplot's escape character, "o" and "*" are kept for K*.
// Open geometric markers (UTF-8; PLplot's SVG driver writes them as text centred on the point)
// for the samples; K* gets filled ones (spec_value_figure).
constexpr const char* kMarkers[] = {"○", "□", "△", "▽", "◇", "☆", "⊕", "⊗"};

// One well-formed UTF-8 sequence at s[i]: its length (1 to 4) with the code point in `cp`, or 0
// for a stray continuation byte, a truncated or overlong sequence, a surrogate or a value above
// U+10FFFF (all of which PLplot's UTF-8 decoder and an XML reader of the SVG would choke on).
std::size_t utf8_sequence(std::string_view s, std::size_t i, char32_t& cp) {
  const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c0 = byte(i);
  if (c0 < 0x80) {
    cp = c0;
    return 1;
  }
  std::size_t n = 0;
  char32_t min = 0;
  if ((c0 & 0xE0) == 0xC0) {
    n = 2, cp = c0 & 0x1F, min = 0x80;
  } else if ((c0 & 0xF0) == 0xE0) {
    n = 3, cp = c0 & 0x0F, min = 0x800;
  } else if ((c0 & 0xF8) == 0xF0) {
    n = 4, cp = c0 & 0x07, min = 0x10000;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  for (std::size_t k = 1; k < n; ++k) {
    if ((byte(i + k) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (byte(i + k) & 0x3F);
  }
  if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return n;
}

// The printable part of `text` (see figure_name), cut to `max_chars` code points with "...".
std::string printable_cut(std::string_view text, std::size_t max_chars) {
  std::string clean;
  std::vector<std::size_t> starts;  // byte offset of each code point in `clean`
  for (std::size_t i = 0; i < text.size();) {
    char32_t cp = 0;
    std::size_t n = utf8_sequence(text, i, cp);
    std::string_view piece;
    if (n == 0) {
      piece = "?", n = 1;  // one '?' per bad byte: the reader sees how much was dropped
    } else if (cp < 0x20 || cp == 0x7F || (cp >= 0x80 && cp < 0xA0)) {
      const bool space = (cp >= 0x09 && cp <= 0x0D) || cp == 0x85;
      piece = space ? " " : "?";
    } else if (cp == 0xFFFE || cp == 0xFFFF) {
      piece = "?";
    } else {
      piece = text.substr(i, n);
    }
    starts.push_back(clean.size());
    clean += piece;
    i += n;
  }
  if (starts.size() <= max_chars) return clean;
  const std::size_t keep = max_chars > 3 ? max_chars - 3 : 0;
  std::string cut = clean.substr(0, starts[keep]);
  while (!cut.empty() && cut.back() == ' ') cut.pop_back();
  return cut + "...";
}

// Every string handed to PLplot goes through here, once: bounded (kFigureTextMax) and with
// PLplot's text escape character '#' doubled, so that a name like "K#1" is drawn as typed
// instead of being read as a font or super/subscript command.
std::string plot_text(std::string_view text) {
  const std::string clean = printable_cut(text, kFigureTextMax);
  std::string out;
  out.reserve(clean.size());
  for (char c : clean) {
    if (c == '#') out += '#';
    out += c;
  }
  return out;
}

// A unit as a figure shows it; unlike a name, an empty unit stays empty (no "(unnamed)").
std::string figure_unit(std::string_view unit) {
  return unit.empty() ? std::string() : figure_name(unit);
}

// PLplot ends the process on a fatal error (after its own message on stderr), with the exit
// status its handler returns. Here the handler ends it itself, with status 3, the documented
// "internal error" (PLplot's own 1 is what `synthesize` uses for "no design meets the specs"):
// by _exit, after removing the temporary output folder, because the figures are drawn on a
// helper thread and exit() would run its handlers and static destructors while the others
// still work.
int on_plplot_exit(PLCHAR_VECTOR) { exit_now(3); }

PLINT sample_colour(std::size_t j) { return static_cast<PLINT>(2 + j % kNumSampleColours); }
const char* sample_marker(std::size_t j) { return kMarkers[j % std::size(kMarkers)]; }

// A scale for axis labels: the SI prefix that puts `max_abs` (in `unit`) between 1 and 1000.
std::pair<double, std::string> axis_scale(double max_abs, const std::string& unit) {
  if (unit.empty() || !(max_abs > 0.0) || !std::isfinite(max_abs)) return {1.0, unit};
  struct Prefix {
    double factor;
    const char* name;
  };
  constexpr Prefix prefixes[] = {{1e9, "n"}, {1e6, "u"}, {1e3, "m"}, {1.0, ""}};
  for (const Prefix& p : prefixes)
    if (max_abs * p.factor < 1000.0 && (p.factor == 1.0 || max_abs * p.factor >= 1.0))
      return {p.factor, std::string(p.name) + unit};
  return {1.0, unit};
}

// PLplot's svg driver writes into memory through this stream (plsfile), and the figure is
// kept (FigureCapture) or goes to disk in one write when it is finished: the driver prints
// every attribute with its own fprintf, which on a file stream flushes every 4 kB.
class SvgSink {
 public:
  SvgSink() : buffer_(new char[kBufferBytes]) {
    const cookie_io_functions_t io{nullptr, &SvgSink::write, nullptr, &SvgSink::close};
    file_ = fopencookie(this, "w", io);
    if (!file_) throw NumericalError("figure: cannot open PLplot's output stream");
    std::setvbuf(file_, buffer_.get(), _IOFBF, kBufferBytes);
    // One thread at a time draws (g_plplot_mutex), so the stream needs no lock of its own: the
    // driver's many fputc/fprintf calls then skip glibc's per-call stream lock.
    __fsetlocking(file_, FSETLOCKING_BYCALLER);
  }
  SvgSink(const SvgSink&) = delete;
  SvgSink& operator=(const SvgSink&) = delete;
  ~SvgSink() {
    if (!closed_) std::fclose(file_);  // PLplot never took it (plinit failed)
  }
  FILE* file() const { return file_; }
  bool closed() const { return closed_; }
  bool failed() const { return failed_; }
  const std::string& bytes() const { return bytes_; }

 private:
  static constexpr std::size_t kBufferBytes = std::size_t{1} << 16;
  // Called by glibc (C frames): no exception may leave it. A write that cannot be kept fails
  // the stream (PLplot goes on; finish() reports it).
  static ssize_t write(void* self, const char* buf, size_t n) noexcept {
    auto* sink = static_cast<SvgSink*>(self);
    try {
      sink->bytes_.append(buf, n);
    } catch (...) {
      sink->failed_ = true;
      return -1;
    }
    return static_cast<ssize_t>(n);
  }
  static int close(void* self) noexcept {
    static_cast<SvgSink*>(self)->closed_ = true;
    return 0;
  }
  std::unique_ptr<char[]> buffer_;  // the stream's buffer: alive until the stream is closed
  FILE* file_ = nullptr;
  std::string bytes_;
  bool closed_ = false, failed_ = false;
};

// The capture of this thread (figures.h FigureCapture), if one is alive.
thread_local FigureCapture* t_capture = nullptr;

class Figure {
 public:
  Figure(const std::string& path, int width, int height, int nx_sub, int ny_sub) : path_(path) {
    g_plplot_errors.clear();
    plsabort(on_plplot_abort);
    plsexit(on_plplot_exit);
    plsdev("svg");
    plsfile(sink_.file());  // the svg driver closes it at plend1
    plspage(90.0, 90.0, width, height, 0, 0);
    plscmap0(kRed, kGreen, kBlue, kNumColours);
    plssub(nx_sub, ny_sub);
    plinit();
    plfontld(1);
    open_ = true;
  }
  Figure(const Figure&) = delete;
  Figure& operator=(const Figure&) = delete;
  ~Figure() { close(); }

  void close() {
    if (!open_) return;
    open_ = false;
    plend1();
    plsabort(nullptr);
    plsexit(nullptr);
  }

  // Closes the figure and writes it to its path (created or truncated, as PLplot would).
  // @throws NumericalError if PLplot reported an error; InputError if the file cannot be written.
  void finish(const std::string& what) {
    close();
    if (!g_plplot_errors.empty())
      throw NumericalError(fmt::format("figure {}: PLplot reported: {}", what, g_plplot_errors));
    if (!sink_.closed())
      throw NumericalError(fmt::format("figure {}: PLplot did not finish its output", what));
    if (sink_.failed())
      throw NumericalError(fmt::format("figure {}: out of memory for its SVG", what));
    const std::string& bytes = sink_.bytes();
    if (t_capture) {
      t_capture->add(std::filesystem::path(path_).filename().string(), bytes);
      return;
    }
    const int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
    if (fd < 0) throw_output_error("create", path_, errno);
    if (const int err = write_all(fd, bytes); err != 0) {
      ::close(fd);
      throw_output_error("write", path_, err);
    }
    if (::close(fd) != 0) throw_output_error("close", path_, errno);
  }

 private:
  std::string path_;
  SvgSink sink_;  // destroyed after the destructor body, so plend1 in close() still has it
  bool open_ = false;
};

void draw_legend(const std::vector<std::string>& labels, const std::vector<PLINT>& colours,
                 const std::vector<PLINT>& opts, const std::vector<PLFLT>& widths,
                 const std::vector<PLINT>& styles, const std::vector<const char*>& symbols) {
  const auto n = static_cast<PLINT>(labels.size());
  std::vector<std::string> shown;
  for (const auto& l : labels) shown.push_back(plot_text(figure_name(l)));
  std::vector<const char*> text;
  for (const auto& l : shown) text.push_back(l.c_str());
  const std::vector<PLFLT> symbol_scales(labels.size(), 1.0);
  const std::vector<PLINT> symbol_numbers(labels.size(), 1);
  const std::vector<PLINT> zeros(labels.size(), 0);
  const std::vector<PLFLT> fzeros(labels.size(), 0.0);
  PLFLT w = 0.0, h = 0.0;
  pllegend(&w, &h, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX,
           PL_POSITION_RIGHT | PL_POSITION_OUTSIDE, 0.02, 0.0, 0.06, 0, 1, 1, 0, 0, n, opts.data(),
           1.0, 0.8, 2.0, 0.0, colours.data(), text.data(), zeros.data(), zeros.data(),
           fzeros.data(), fzeros.data(), colours.data(), styles.data(), widths.data(),
           colours.data(), symbol_scales.data(), symbol_numbers.data(), symbols.data());
}

}  // namespace

StepFigureData step_figure_data(const SpecFile& spec, const DesignResult& result) {
  StepFigureData d;
  const int k = first_position_spec(spec);
  if (k < 0) return d;
  const MeasureSpec& m = spec.specs[static_cast<std::size_t>(k)];
  std::vector<const StateSpace*> systems;
  for (std::size_t j = 0; j < result.samples.size(); ++j)
    if (result.samples[j].usable && result.samples[j].loop.internally_stable) {
      d.curves.push_back({result.samples[j].name, sample_colour(j), 1.2, 1});
      systems.push_back(&result.samples[j].loop.H);
    }
  // Continuous step responses; in the sampled domain K*'s continuous counterpart, when it exists.
  if (has_kstar(result) && result.combined.has_continuous) {
    d.curves.push_back({result.combined.domain == DesignDomain::kSampled ? "K* (cont.)" : "K*",
                        kKStarBand, 5.0, 1, true});
    systems.push_back(&result.combined.loop.H);
  }
  if (d.curves.empty()) return d;
  d.spec_index = k;

  // Output i is plotted for a step on input i when the spec pairs them (same count, e.g.
  // d_n -> eps_n, d_b -> eps_b), else for a step on the spec's first input.
  d.n_out = std::min<std::size_t>(m.outputs.size(), 4);
  d.paired = m.inputs.size() == m.outputs.size();
  // Each plotted response, output by output and curve by curve, to `use(i, response)`.
  auto for_each_response = [&](const Eigen::VectorXd& grid, const auto& use) {
    for (std::size_t i = 0; i < d.n_out; ++i) {
      const int in = m.inputs[d.paired ? i : 0];
      for (const StateSpace* H : systems) {
        // Only the plotted output row of the loop: the step response of (A, B_in, c_i, d_i).
        const StateSpace row{H->A, H->B, H->C.row(m.outputs[i]), H->D.row(m.outputs[i])};
        use(i, step_response(row, in, 1.0, grid));
      }
    }
  };
  // The grid from the slowest pole of all loops is long enough for every mode, but the plotted
  // channels often settle much sooner (the slow pole may be on another axis): plot 1.5 times
  // the time after which every curve stays within 1 % of its final value.
  // The long responses are read once each and not kept: 4,001 points per curve and output, about
  // 0.9 MB in all on the paper's case, is memory a new process pays for page by page (~8 us a
  // page on this host), while one response at a time reuses the same 32 kB.
  Eigen::VectorXd t = step_time_grid(systems, 4001);
  {
    Eigen::Index settle = 1;
    for_each_response(t, [&](std::size_t, const Eigen::MatrixXd& y) {
      const auto v = y.row(0);
      const double final_value = v(v.size() - 1);
      const double band = 0.01 * std::max(std::abs(final_value), v.cwiseAbs().maxCoeff());
      Eigen::Index last_out = 0;
      for (Eigen::Index s = 0; s < v.size(); ++s)
        if (std::abs(v(s) - final_value) > band) last_out = s;
      settle = std::max(settle, last_out + 1);
    });
    const double t_plot =
        std::min(t(t.size() - 1), 1.5 * t(std::min<Eigen::Index>(settle, t.size() - 1)));
    t = Eigen::VectorXd::LinSpaced(801, 0.0, t_plot);
  }
  d.y.assign(d.n_out, {});  // [output][curve]
  for_each_response(
      t, [&](std::size_t i, const Eigen::MatrixXd& y) { d.y[i].push_back(y.row(0).transpose()); });
  d.t = std::move(t);
  return d;
}

namespace {

std::string step_figure(const SpecFile& spec, const StepFigureData& d,
                        const std::string& directory) {
  if (d.spec_index < 0) return "";
  const MeasureSpec& m = spec.specs[static_cast<std::size_t>(d.spec_index)];
  const auto& curves = d.curves;
  const Eigen::VectorXd& t = d.t;
  const auto& y = d.y;
  const std::size_t n_out = d.n_out;
  const bool paired = d.paired;
  const double t_max = t(t.size() - 1);
  const auto [t_factor, t_unit] = axis_scale(t_max, "s");
  const std::string file = "step_response.svg";
  Figure fig(directory + "/" + file, 1000, static_cast<int>(260 * n_out + 80), 1,
             static_cast<int>(n_out));
  for (std::size_t i = 0; i < n_out; ++i) {
    double lo = 0.0, hi = 0.0;
    for (const auto& v : y[i]) {
      lo = std::min(lo, v.minCoeff());
      hi = std::max(hi, v.maxCoeff());
    }
    const std::string out_name = figure_name(m.output_names[i]);
    const std::string unit = figure_unit(channel_unit(spec.plant, m.output_names[i]));
    const auto [y_factor, y_unit] = axis_scale(std::max(std::abs(lo), std::abs(hi)), unit);
    if (!(hi > lo)) {
      lo -= 1.0 / y_factor;
      hi += 1.0 / y_factor;
    }
    const double margin = 0.05 * (hi - lo);
    pladv(0);
    plvpor(0.09, 0.78, 0.16, 0.88);
    plcol0(1);
    plwidth(1.0);
    pllsty(1);
    plwind(0.0, t_max * t_factor, (lo - margin) * y_factor, (hi + margin) * y_factor);
    plbox("bcntg", 0.0, 0, "bcntvg", 0.0, 0);
    const std::string& raw_in = m.input_names[paired ? i : 0];
    const std::string in_name = figure_name(raw_in);
    const std::string in_unit = figure_unit(channel_unit(spec.plant, raw_in));
    pllab(plot_text(fmt::format("t ({})", t_unit)).c_str(),
          plot_text(fmt::format("{} ({})", out_name, y_unit)).c_str(),
          plot_text(fmt::format("{}: {} for a unit step on {}{}", figure_name(m.name), out_name,
                                in_name, in_unit.empty() ? "" : " (1 " + in_unit + ")"))
              .c_str());
    std::vector<PLFLT> tx(static_cast<std::size_t>(t.size())), yy(tx.size());
    for (Eigen::Index s = 0; s < t.size(); ++s) tx[static_cast<std::size_t>(s)] = t(s) * t_factor;
    // Each curve drawn through the points a 1000-pixel-wide plot needs: every dropped sample
    // within 2e-4 of the panel's height of the drawn line (0.04 px). Smooth step responses
    // keep a few dozen of the 801 points, and the SVG (PLplot prints every vertex) shrinks
    // from ~370 kB with it.
    const double tol = 2e-4 * (hi - lo + 2.0 * margin) * y_factor;
    std::vector<PLFLT> dx, dy;
    std::vector<std::size_t> order;  // the bands first, under the other curves
    for (std::size_t c = 0; c < curves.size(); ++c)
      if (curves[c].under) order.push_back(c);
    for (std::size_t c = 0; c < curves.size(); ++c)
      if (!curves[c].under) order.push_back(c);
    for (const std::size_t c : order) {
      for (Eigen::Index s = 0; s < t.size(); ++s)
        yy[static_cast<std::size_t>(s)] = y[i][c](s) * y_factor;
      dx.clear();
      dy.clear();
      for (std::size_t s : decimate_polyline(tx, yy, tol)) {
        dx.push_back(tx[s]);
        dy.push_back(yy[s]);
      }
      plcol0(curves[c].colour);
      plwidth(curves[c].width);
      pllsty(curves[c].style);
      plline(static_cast<PLINT>(dx.size()), dx.data(), dy.data());
    }
    pllsty(1);
    plwidth(1.0);
    std::vector<std::string> labels;
    std::vector<PLINT> colours, opts, styles;
    std::vector<PLFLT> widths;
    std::vector<const char*> symbols;
    for (const auto& c : curves) {
      labels.push_back(c.label);
      colours.push_back(c.colour);
      opts.push_back(PL_LEGEND_LINE);
      widths.push_back(c.width);
      styles.push_back(c.style);
      symbols.push_back("");
    }
    plcol0(1);
    draw_legend(labels, colours, opts, widths, styles, symbols);
  }
  fig.finish(file);
  return file;
}

// A label split at its underscores into lines of at most ~8 characters (words joined back
// while they fit), so that six names side by side on a 1000-pixel figure do not touch.
std::vector<std::string> wrap_label(const std::string& name) {
  std::vector<std::string> words, lines;
  std::string w;
  for (char c : name) {
    if (c == '_' || c == ' ') {
      if (!w.empty()) words.push_back(w), w.clear();
    } else {
      w += c;
    }
  }
  if (!w.empty()) words.push_back(w);
  for (const std::string& word : words) {
    if (!lines.empty() && lines.back().size() + 1 + word.size() <= 8)
      lines.back() += "_" + word;
    else
      lines.push_back(word);
  }
  if (lines.empty()) lines.push_back(name);
  return lines;
}

std::string spec_value_figure(const SpecFile& spec, const DesignResult& result,
                              const std::string& directory) {
  const std::size_t n_specs = spec.specs.size();
  struct Series {
    std::string label;
    std::vector<double> x, y;  // spec position, value / max
    PLINT colour;
    const char* marker;
  };
  std::vector<Series> series;
  const std::size_t n_series = result.samples.size() + 3;
  std::size_t idx = 0;
  auto add = [&](const std::string& label, const std::vector<double>& values, PLINT colour,
                 const char* marker) {
    Series s{label, {}, {}, colour, marker};
    const double offset =
        0.5 * (static_cast<double>(idx) + 0.5) / static_cast<double>(n_series) - 0.25;
    ++idx;
    for (std::size_t k = 0; k < n_specs && k < values.size(); ++k) {
      const double v = values[k] / spec.specs[k].max;
      if (!std::isfinite(v)) continue;
      s.x.push_back(static_cast<double>(k + 1) + offset);
      s.y.push_back(v);
    }
    if (!s.x.empty()) series.push_back(std::move(s));
  };
  for (std::size_t j = 0; j < result.samples.size(); ++j)
    if (result.samples[j].usable)
      add(result.samples[j].name, result.samples[j].values, sample_colour(j), sample_marker(j));
  if (has_kstar(result)) {
    add("K* bound", result.combined.bound, 1, "+");
    add("K* exact", result.combined.exact, 1, "●");
    add("K* sampled", result.combined.sampled, 9, "■");
  }
  if (series.empty() || n_specs == 0) return "";

  double lo = 1.0, hi = 1.0;
  for (const auto& s : series)
    for (double v : s.y) {
      if (v > 0.0) lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  const bool log_axis = hi / lo > 30.0;
  auto ymap = [&](double v) { return log_axis ? std::log10(std::max(v, lo)) : v; };
  const double y0 = log_axis ? std::log10(lo) - 0.1 : 0.0;
  const double y1 = log_axis ? std::log10(hi) + 0.1 : 1.1 * hi;

  const std::string file = "spec_values.svg";
  Figure fig(directory + "/" + file, 1000, 560, 1, 1);
  pladv(0);
  plvpor(0.09, 0.80, 0.26, 0.88);
  plcol0(1);
  const double x0 = 0.5, x1 = static_cast<double>(n_specs) + 0.5;
  plwind(x0, x1, y0, y1);
  plbox("bc", 0.0, 0, log_axis ? "bcnstvlg" : "bcntvg", 0.0, 0);
  pllab("", log_axis ? "value / threshold (log scale)" : "value / threshold",
        "Spec values normalized by their thresholds (<= 1 meets the spec)");
  // Each name wrapped at its underscores (contour_position -> contour / position), one word
  // per line, and the measure below in parentheses: long names side by side ran into each
  // other on one line.
  for (std::size_t k = 0; k < n_specs; ++k) {
    const double pos = (static_cast<double>(k + 1) - x0) / (x1 - x0);
    const std::vector<std::string> lines = wrap_label(figure_name(spec.specs[k].name));
    double disp = 1.5;
    for (const std::string& line : lines) {
      plmtex("b", disp, pos, 0.5, plot_text(line).c_str());
      disp += 1.1;
    }
    plmtex("b", disp, pos, 0.5, fmt::format("({})", to_string(spec.specs[k].measure)).c_str());
  }
  // The threshold line, value / max = 1.
  const PLFLT tx[2] = {x0, x1}, ty[2] = {ymap(1.0), ymap(1.0)};
  plcol0(kThreshold);
  plwidth(2.0);
  plline(2, tx, ty);
  plwidth(1.0);
  for (const auto& s : series) {
    std::vector<PLFLT> yy;
    for (double v : s.y) yy.push_back(ymap(v));
    plcol0(s.colour);
    plstring(static_cast<PLINT>(s.x.size()), s.x.data(), yy.data(), s.marker);
  }
  std::vector<std::string> labels;
  std::vector<PLINT> colours, opts, styles;
  std::vector<PLFLT> widths;
  std::vector<const char*> symbols;
  for (const auto& s : series) {
    labels.push_back(s.label);
    colours.push_back(s.colour);
    opts.push_back(PL_LEGEND_SYMBOL);
    widths.push_back(1.0);
    styles.push_back(1);
    symbols.push_back(s.marker);
  }
  labels.push_back("threshold");
  colours.push_back(kThreshold);
  opts.push_back(PL_LEGEND_LINE);
  widths.push_back(2.0);
  styles.push_back(1);
  symbols.push_back("");
  plcol0(1);
  draw_legend(labels, colours, opts, widths, styles, symbols);
  fig.finish(file);
  return file;
}

}  // namespace

std::string figure_name(std::string_view name, std::size_t max_chars) {
  std::string shown = printable_cut(name, max_chars);
  if (shown.find_first_not_of(' ') == std::string::npos) return "(unnamed)";
  return shown;
}

Eigen::VectorXd step_time_grid(const std::vector<const StateSpace*>& systems, int n) {
  if (n < 2)
    throw InputError(fmt::format("step_time_grid: expected at least 2 points but found {}", n));
  double slowest = std::numeric_limits<double>::infinity();
  for (const StateSpace* s : systems) {
    if (s == nullptr || s->is_static()) continue;
    const double r = -max_real_pole(*s);
    if (r > 0.0 && std::isfinite(r)) slowest = std::min(slowest, r);
  }
  if (!std::isfinite(slowest))
    throw InputError("step_time_grid: no system with a stable pole to size the time grid on");
  return Eigen::VectorXd::LinSpaced(n, 0.0, 8.0 / slowest);
}

namespace {

// The march of step_response on raw column-major buffers: cm (ny x nx), phi (nx x nx), g (nx),
// u0 (ny), y (ny x n_t). NX > 0: the state count nx fixed at compile time (the compiler then
// unrolls the sums); NX = 0: nx at run time.
template <int NX>
void march(Eigen::Index nx, Eigen::Index ny, const double* cm, const double* phi, const double* g,
           const double* u0, double* y, Eigen::Index n_t) {
  const Eigen::Index n = NX > 0 ? NX : nx;
  constexpr std::size_t kFixed = NX > 0 ? 2 * NX : 1;
  std::array<double, kFixed> fixed_size{};
  std::vector<double> sized(NX > 0 ? 0 : static_cast<std::size_t>(2 * nx), 0.0);
  double* x = NX > 0 ? fixed_size.data() : sized.data();
  double* x_next = x + n;
  for (Eigen::Index s = 0; s < n_t; ++s, y += ny) {
    for (Eigen::Index r = 0; r < ny; ++r) {
      double acc = u0[r];
      for (Eigen::Index j = 0; j < n; ++j) acc += cm[r + j * ny] * x[j];
      y[r] = acc;
    }
    for (Eigen::Index i = 0; i < n; ++i) {
      double acc = g[i];
      for (Eigen::Index j = 0; j < n; ++j) acc += phi[i + j * n] * x[j];
      x_next[i] = acc;
    }
    for (Eigen::Index i = 0; i < n; ++i) x[i] = x_next[i];  // a copy keeps fixed x in registers
  }
}

void march_step_response(Eigen::Index nx, Eigen::Index ny, const double* cm, const double* phi,
                         const double* g, const double* u0, double* y, Eigen::Index n_t) {
  switch (nx) {
    case 1:
      return march<1>(nx, ny, cm, phi, g, u0, y, n_t);
    case 2:
      return march<2>(nx, ny, cm, phi, g, u0, y, n_t);
    case 3:
      return march<3>(nx, ny, cm, phi, g, u0, y, n_t);
    case 4:
      return march<4>(nx, ny, cm, phi, g, u0, y, n_t);
    default:
      return march<0>(nx, ny, cm, phi, g, u0, y, n_t);
  }
}

}  // namespace

Eigen::MatrixXd step_response(const StateSpace& sys, int input, double amplitude,
                              const Eigen::VectorXd& t) {
  if (input < 0 || input >= sys.n_inputs())
    throw InputError(fmt::format("step_response: input {} out of range for a system with {} inputs",
                                 input, sys.n_inputs()));
  const Eigen::Index n_t = t.size();
  Eigen::MatrixXd y(sys.n_outputs(), n_t);
  const Eigen::VectorXd u_col = amplitude * sys.D.col(input);
  if (sys.is_static() || n_t == 0) {
    for (Eigen::Index s = 0; s < n_t; ++s) y.col(s) = u_col;
    return y;
  }
  if (n_t < 2 || !(t(0) == 0.0))
    throw InputError("step_response: the time grid must start at t = 0 and have at least 2 points");
  const double dt = t(1) - t(0);
  for (Eigen::Index s = 1; s < n_t; ++s)
    if (!(std::abs((t(s) - t(s - 1)) - dt) <= 1e-9 * std::max(dt, std::abs(t(s)))))
      throw InputError(fmt::format("step_response: the time grid is not uniform at index {}", s));
  // Only the states of the parts that connect the input to an output move y
  // (decoupled_blocks): a part without the input stays at rest, one without an output is not
  // seen. On a loop of decoupled axes that is one axis's states, not all of them.
  std::vector<Eigen::Index> moving;
  for (const DecoupledBlock& b :
       decoupled_blocks(StateSpace{sys.A, sys.B.col(input), sys.C, sys.D.col(input)}))
    if (!b.inputs.empty() && !b.outputs.empty())
      moving.insert(moving.end(), b.states.begin(), b.states.end());
  std::sort(moving.begin(), moving.end());
  const Eigen::Index nx = static_cast<Eigen::Index>(moving.size());
  const Eigen::MatrixXd Cm = sys.C(Eigen::all, moving);
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(nx + 1, nx + 1);
  M.topLeftCorner(nx, nx) = sys.A(moving, moving) * dt;
  M.topRightCorner(nx, 1) = sys.B(moving, Eigen::seqN(input, 1)) * dt;
  const Eigen::MatrixXd E = M.exp();
  const Eigen::MatrixXd Phi = E.topLeftCorner(nx, nx);
  const Eigen::VectorXd gamma = amplitude * E.topRightCorner(nx, 1);
  if (!Phi.allFinite() || !gamma.allFinite())
    throw NumericalError(
        "step_response: the matrix exponential of the step-response grid is not finite");
  // y(:, s) = u_col + Cm x_s, x_{s+1} = gamma + Phi x_s, written out: the moving part is a few
  // states (one axis of a loop: 2 on the paper's case), where a library product's call costs more
  // than its arithmetic, and for up to 4 states with the sizes fixed, which the compiler unrolls
  // (142 instructions per point with the sizes as variables, the step figure's responses 1 ms of
  // the run's critical path). Same sums in the same order either way, so the same bits.
  march_step_response(nx, y.rows(), Cm.data(), Phi.data(), gamma.data(), u_col.data(), y.data(),
                      n_t);
  return y;
}

int first_position_spec(const SpecFile& spec) {
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    const MeasureSpec& m = spec.specs[k];
    if (m.measure == MeasureKind::kRobust || m.outputs.empty() || m.inputs.empty()) continue;
    const bool all_m =
        std::all_of(m.output_names.begin(), m.output_names.end(),
                    [&](const std::string& n) { return channel_unit(spec.plant, n) == "m"; });
    if (all_m) return static_cast<int>(k);
  }
  return -1;
}

FigureCapture::FigureCapture() : outer_(t_capture) { t_capture = this; }
FigureCapture::~FigureCapture() { t_capture = outer_; }
void FigureCapture::add(std::string name, std::string bytes) {
  figures_.emplace_back(std::move(name), std::move(bytes));
}

void warm_up_plplot() {
  const std::lock_guard<std::mutex> lock(g_plplot_mutex);
  FigureCapture discard;  // a 1 x 1 page, kept in memory and dropped
  Figure fig("warm-up.svg", 1, 1, 1, 1);
  fig.finish("warm-up");
}

std::vector<std::string> write_figures(const SpecFile& spec, const DesignResult& result,
                                       const std::string& directory) {
  return write_figures(spec, result, directory, step_figure_data(spec, result));
}

std::vector<std::string> write_figures(const SpecFile& spec, const DesignResult& result,
                                       const std::string& directory, const StepFigureData& step) {
  const std::lock_guard<std::mutex> lock(g_plplot_mutex);
  std::vector<std::string> files;
  if (std::string f = step_figure(spec, step, directory); !f.empty()) files.push_back(f);
  if (std::string f = spec_value_figure(spec, result, directory); !f.empty()) files.push_back(f);
  return files;
}

std::vector<std::string> write_figures(const SpecFile& spec, const DesignResult& result,
                                       const std::string& directory,
                                       const std::shared_future<StepFigureData>& step) {
  const std::lock_guard<std::mutex> lock(g_plplot_mutex);
  const std::string values = spec_value_figure(spec, result, directory);
  std::vector<std::string> files;
  if (std::string f = step_figure(spec, step.get(), directory); !f.empty()) files.push_back(f);
  if (!values.empty()) files.push_back(values);
  return files;
}

std::string write_servo_sweep_figure(const SpecFile& spec, const DesignResult& result,
                                     const std::string& directory) {
  const CombinedResult& c = result.combined;
  if (!has_kstar(result) || c.servo_sweep.empty()) return "";
  ChartPanel rho{"Sampled loop with K*: spectral radius against the servo rate (< 1 is stable)",
                 "servo rate",
                 "Hz",
                 "spectral radius",
                 "",
                 {},
                 false,
                 {1.0}};
  Series r{"K*", {}, {}, true};
  for (const auto& pt : c.servo_sweep) {
    r.x.push_back(pt.rate_hz);
    r.y.push_back(pt.spectral_radius);
  }
  rho.series.push_back(std::move(r));
  ChartPanel val{"Sampled spec values of K* / threshold (<= 1 meets the spec)",
                 "servo rate",
                 "Hz",
                 "value / threshold",
                 "",
                 {},
                 false,
                 {1.0}};
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    Series s{figure_name(spec.specs[k].name), {}, {}, true};
    for (const auto& pt : c.servo_sweep)
      if (k < pt.sampled.size() && std::isfinite(pt.sampled[k]) && pt.sampled[k] > 0.0) {
        s.x.push_back(pt.rate_hz);
        s.y.push_back(pt.sampled[k] / spec.specs[k].max);
      }
    if (!s.x.empty()) val.series.push_back(std::move(s));
  }
  std::vector<ChartPanel> panels{rho};
  if (!val.series.empty()) panels.push_back(std::move(val));
  const std::string file = "servo_sweep.svg";
  write_line_chart(directory + "/" + file, panels);
  return file;
}

void write_path_3d(const std::string& path, const std::string& title,
                   const std::vector<Curve3>& curves) {
  double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                  std::numeric_limits<double>::infinity()},
         hi[3] = {-std::numeric_limits<double>::infinity(),
                  -std::numeric_limits<double>::infinity(),
                  -std::numeric_limits<double>::infinity()};
  for (const Curve3& c : curves) {
    if (c.x.size() != c.y.size() || c.x.size() != c.z.size())
      throw InputError("write_path_3d: x, y and z sizes differ");
    for (std::size_t i = 0; i < c.x.size(); ++i) {
      const double p[3] = {c.x[i], c.y[i], c.z[i]};
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) continue;
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    }
  }
  if (!(hi[0] >= lo[0])) throw InputError("write_path_3d: no finite point");
  // Equal scales: every axis spans the largest extent (mm), centred on the data.
  double span = 0.0;
  for (int a = 0; a < 3; ++a) span = std::max(span, hi[a] - lo[a]);
  span = std::max(span, 1e-9) * 1e3 * 1.05;
  double c0[3];
  for (int a = 0; a < 3; ++a) c0[a] = 0.5 * (lo[a] + hi[a]) * 1e3;
  const std::lock_guard<std::mutex> lock(g_plplot_mutex);
  Figure fig(path, 800, 700, 1, 1);
  pladv(0);
  plvpor(0.12, 0.78, 0.0, 0.92);
  plwind(-1.0, 1.0, -0.9, 1.5);
  plcol0(1);
  plw3d(1.0, 1.0, 1.0, c0[0] - 0.5 * span, c0[0] + 0.5 * span, c0[1] - 0.5 * span,
        c0[1] + 0.5 * span, c0[2] - 0.5 * span, c0[2] + 0.5 * span, 30.0, -60.0);
  plbox3("bnstu", "x (mm)", 0.0, 0, "bnstu", "y (mm)", 0.0, 0, "bnst", "", 0.0, 0);
  plmtex("l", 4.0, 0.55, 0.5, "z (mm)");  // plbox3's own z label lands on both sides
  plmtex("t", 1.0, 0.5, 0.5, plot_text(title).c_str());
  std::vector<std::string> labels;
  std::vector<PLINT> colours, opts, styles;
  std::vector<PLFLT> widths;
  std::vector<const char*> symbols;
  for (std::size_t k = 0; k < curves.size(); ++k) {
    const Curve3& c = curves[k];
    std::vector<PLFLT> xf, yf, zf;
    for (std::size_t i = 0; i < c.x.size(); ++i)
      if (std::isfinite(c.x[i]) && std::isfinite(c.y[i]) && std::isfinite(c.z[i])) {
        xf.push_back(c.x[i] * 1e3);
        yf.push_back(c.y[i] * 1e3);
        zf.push_back(c.z[i] * 1e3);
      }
    // plline3 writes one SVG element per segment: keep the points the drawing needs. Each
    // coordinate decimated along the sample index to 1e-4 of the box, the union of the kept
    // points stays within 2e-4 of the box per coordinate (0.1 px).
    std::vector<double> index(xf.size());
    for (std::size_t i = 0; i < index.size(); ++i) index[i] = static_cast<double>(i);
    std::vector<std::size_t> keep;
    for (const auto* coord : {&xf, &yf, &zf}) {
      const auto kk = decimate_polyline(index, *coord, 1e-4 * span);
      keep.insert(keep.end(), kk.begin(), kk.end());
    }
    std::sort(keep.begin(), keep.end());
    keep.erase(std::unique(keep.begin(), keep.end()), keep.end());
    std::vector<PLFLT> x, y, z;
    for (std::size_t i : keep) x.push_back(xf[i]), y.push_back(yf[i]), z.push_back(zf[i]);
    const PLINT colour = k == 0 ? 1 : sample_colour(k - 1);
    plcol0(colour);
    pllsty(c.style);
    plwidth(k == 0 ? 2.0 : 1.2);
    plline3(static_cast<PLINT>(x.size()), x.data(), y.data(), z.data());
    labels.push_back(c.label);
    colours.push_back(colour);
    opts.push_back(PL_LEGEND_LINE);
    widths.push_back(k == 0 ? 2.0 : 1.2);
    styles.push_back(c.style);
    symbols.push_back("");
  }
  pllsty(1);
  plwidth(1.0);
  plcol0(1);
  draw_legend(labels, colours, opts, widths, styles, symbols);
  fig.finish(path);
}

void write_line_chart(const std::string& path, const std::vector<ChartPanel>& panels) {
  if (panels.empty()) throw InputError("write_line_chart: no panels");
  const std::lock_guard<std::mutex> lock(g_plplot_mutex);
  Figure fig(path, 880, 300 * static_cast<int>(panels.size()), 1, static_cast<int>(panels.size()));
  for (const ChartPanel& panel : panels) {
    double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo;
    double y_lo = x_lo, y_hi = -x_lo;
    for (const Series& s : panel.series) {
      if (s.x.size() != s.y.size()) throw InputError("write_line_chart: x and y sizes differ");
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
        if (panel.log_y && !(s.y[i] > 0.0)) continue;
        x_lo = std::min(x_lo, s.x[i]), x_hi = std::max(x_hi, s.x[i]);
        y_lo = std::min(y_lo, s.y[i]), y_hi = std::max(y_hi, s.y[i]);
      }
    }
    for (double h : panel.hlines)
      if (std::isfinite(h) && (!panel.log_y || h > 0.0))
        y_lo = std::min(y_lo, h), y_hi = std::max(y_hi, h);
    if (!(x_hi >= x_lo) || !(y_hi >= y_lo))
      throw InputError(fmt::format("write_line_chart: panel '{}' has no finite data", panel.title));
    if (x_hi == x_lo) x_hi = x_lo + 1.0;
    // Markers sit on the data's extreme x values: pad so that they are not cut in half.
    if (std::any_of(panel.series.begin(), panel.series.end(),
                    [](const Series& s) { return s.markers; })) {
      const double pad = 0.04 * (x_hi - x_lo);
      x_lo -= pad, x_hi += pad;
    }
    const auto [xf, xu] = axis_scale(std::max(std::abs(x_lo), std::abs(x_hi)), panel.x_unit);
    double yf = 1.0;
    std::string yu = panel.y_unit;
    double ylo, yhi;
    if (panel.log_y) {
      ylo = std::floor(std::log10(y_lo));
      yhi = std::ceil(std::log10(y_hi));
      if (yhi <= ylo) yhi = ylo + 1.0;
    } else {
      std::tie(yf, yu) = axis_scale(std::max(std::abs(y_lo), std::abs(y_hi)), panel.y_unit);
      const double margin = 0.05 * std::max(y_hi - y_lo, 1e-300);
      ylo = (y_lo - margin) * yf;
      yhi = (y_hi + margin) * yf;
      if (yhi <= ylo) yhi = ylo + 1.0;
    }
    pladv(0);
    plvpor(0.09, 0.66, 0.16, 0.88);  // room on the right for the legend
    plcol0(1);
    plwind(x_lo * xf, x_hi * xf, ylo, yhi);
    plbox("bcntg", 0.0, 0, panel.log_y ? "bcnstvlg" : "bcntvg", 0.0, 0);
    const std::string xl = xu.empty() ? panel.x_label : fmt::format("{} ({})", panel.x_label, xu);
    const std::string yl = yu.empty() ? panel.y_label : fmt::format("{} ({})", panel.y_label, yu);
    pllab(plot_text(xl).c_str(), plot_text(yl).c_str(), plot_text(panel.title).c_str());
    std::vector<std::string> labels;
    std::vector<PLINT> colours, opts, styles;
    std::vector<PLFLT> widths;
    std::vector<const char*> symbols;
    for (std::size_t k = 0; k < panel.series.size(); ++k) {
      const Series& s = panel.series[k];
      const PLINT colour = k == 0 ? 1 : sample_colour(k - 1);
      plcol0(colour);
      plwidth(k == 0 ? 2.0 : 1.3);
      std::vector<PLFLT> xs, ys;
      auto flush = [&] {
        if (xs.empty()) return;
        if (s.markers)
          plstring(static_cast<PLINT>(xs.size()), xs.data(), ys.data(), sample_marker(k));
        else
          plline(static_cast<PLINT>(xs.size()), xs.data(), ys.data());
        xs.clear(), ys.clear();
      };
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        const bool ok =
            std::isfinite(s.x[i]) && std::isfinite(s.y[i]) && (!panel.log_y || s.y[i] > 0.0);
        if (!ok) {
          flush();
          continue;
        }
        xs.push_back(s.x[i] * xf);
        ys.push_back(panel.log_y ? std::log10(s.y[i]) : s.y[i] * yf);
      }
      flush();
      labels.push_back(s.label);
      colours.push_back(colour);
      opts.push_back(s.markers ? PL_LEGEND_SYMBOL : PL_LEGEND_LINE);
      styles.push_back(1);
      widths.push_back(k == 0 ? 2.0 : 1.3);
      symbols.push_back(sample_marker(k));
    }
    plwidth(2.0);
    plcol0(kThreshold);
    for (double h : panel.hlines) {
      if (!std::isfinite(h) || (panel.log_y && !(h > 0.0))) continue;
      const PLFLT hy = panel.log_y ? std::log10(h) : h * yf;
      PLFLT tx[2] = {x_lo * xf, x_hi * xf}, ty[2] = {hy, hy};
      plline(2, tx, ty);
    }
    plwidth(1.0);
    plcol0(1);
    if (!labels.empty()) draw_legend(labels, colours, opts, widths, styles, symbols);
  }
  fig.finish(path);
}

}  // namespace ccs::reports_detail

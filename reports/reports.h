#pragma once
// The outputs of one design run (paper Sec. 3.3, Tables I-III): a machine-readable record
// (design.json), a report a designer reads (report.md), the gains of K* for a servo loop
// (gains.json and a C99 header gains.h) and SVG figures (PLplot).
//
// Conventions, stated once: all numbers are SI (m, m/s, m/s^2, N, s, rad/s); the controller
// acts as u = K y (positive feedback, paper Eq. 47; see plant_models/generalized_plant.h);
// every text output is deterministic: the same SpecFile and DesignResult give byte-identical
// files (no timestamps, fixed key order, doubles printed with %.17g, non-finite -> null).

#include <string>
#include <vector>

#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/verify.h"

namespace ccs {

struct OutputOptions {
  std::string directory;     // output folder; created (with its parents) if missing
  bool figures = true;       // also write the SVG figures
  std::string tool_version;  // e.g. "0.1.0", for "How to reproduce"
  std::string command_line;  // as typed, for "How to reproduce"
};

struct WrittenOutputs {
  std::string directory;           // options.directory
  std::vector<std::string> files;  // paths of the outputs written, in their final place (the
                                   // manifest ".ccsynth-outputs" is not listed)
};

/// @throws InputError if `directory` cannot be an output folder: it is empty, or it is the file
/// system root (lexically, e.g. "/" or "/tmp/..", or after resolving symlinks). Nothing is
/// touched. write_design_outputs() checks this first; a caller may check it before a long run.
void check_output_directory(const std::string& directory);

/// Writes design.json, report.md, gains.json, gains.h and (if options.figures) the SVG figures
/// step_response.svg and spec_values.svg into options.directory, atomically: everything is
/// first written (and fsync'ed) into a fresh temporary folder -- inside the output folder if
/// it exists, else the sibling "<dir>.tmp-<pid>" -- then moved with rename(2): a new folder as
/// a whole; into an existing folder file by file over the old versions (which are restored if
/// a later rename fails).
/// The output set is replaced as one unit: the hidden manifest ".ccsynth-outputs" (one line
/// "<sha256>  <name>" per output, the format of sha256sum) lists what the run wrote, and the
/// next run into the folder removes, after its own files are in place, the files of the old
/// manifest it does not write again, if they still hold what was written (so a run without K*
/// leaves no gains.h of an earlier design beside its design.json). Files in the folder that
/// this tool did not write, or that were changed since, are never touched. The replacement
/// runs under an advisory lock (flock on ".ccsynth-lock" in the folder, removed again), so
/// concurrent runs into one folder take turns.
/// On any failure the temporary folder is removed and no half-written file is left; also on
/// SIGINT, SIGTERM, SIGHUP, SIGQUIT and, as a best effort, crashes (SIGSEGV, SIGBUS, SIGFPE,
/// SIGILL, SIGABRT) and exit(): handlers are installed for the call over signals at their
/// default action only, remove the temporary folder and re-raise the signal with its default
/// action (a signal during the final renames is raised once they are done).
/// @throws InputError if the folder cannot be created or written (naming the path and errno),
/// or check_output_directory() refuses it.
/// @throws NumericalError if K* holds non-finite numbers or a figure cannot be drawn.
[[nodiscard]] WrittenOutputs write_design_outputs(const SpecFile& spec, const DesignResult& result,
                                                  const OutputOptions& options,
                                                  const VerificationReport* verification = nullptr);

/// For programs: starts the figures' own thread, which loads PLplot's library at once (dlopen,
/// with its eleven dependencies: about 2 ms of the 3 the start-up takes) and then draws the
/// figures of every write_design_outputs on the thread that has PLplot loaded. It makes no
/// PLplot call until warm_up_figures(), so no PLplot error can end the process before the
/// program has checked its input. Call once, early in main() and after the worker pool
/// (start_worker_threads(): a thread created while the library loads waits for the dynamic
/// loader's lock). Before main() returns or calls exit(), call wait_for_figure_thread(); fork
/// only after it too (a fork taken while the thread loads PLplot or draws may hang at its first
/// figure: the load's one-time guard and PLplot's lock belong to the parent's thread). Never
/// throws: without a thread, and in a fork of the process, the figures are drawn as if it had
/// not been called; a library that cannot be loaded is reported by require_figures() and by the
/// first figure. Not thread-safe: one call, from one thread.
void start_figure_thread() noexcept;

/// Does the figures' one-time start-up (PLplot's library if it is not loaded yet, then its svg
/// driver and tables, 1-3 ms) so that write_design_outputs does not wait for it: on the
/// figures' thread if start_figure_thread() started it (the call returns at once), else here on
/// the calling thread (call it on a spare thread while the design runs). Thread-safe; calling it
/// again costs a few microseconds. Never throws: a PLplot error here is reported again when the
/// figures are drawn; a fatal one (PLplot cannot go on) ends the process with status 3, as it would
/// at the first figure.
void warm_up_figures() noexcept;

/// Waits until the figures' thread (start_figure_thread()) has done everything it was given,
/// the library's loading included; returns at once if it was not started. Never throws.
void wait_for_figure_thread() noexcept;

/// @throws NumericalError naming the library if PLplot cannot be loaded (a broken installation),
/// so that a caller can stop before long work whose figures could not be drawn. Waits for a
/// warm_up_figures() in progress; afterwards it costs a few microseconds.
void require_figures();

/// design.json: spec_file, plant, specs, samples, lp, exact_lambda, generation,
/// given_samples, structured, answers (the answers side by side; empty without generation or
/// a structured gain), combined, meets_all, verdict, notes, verification, tool_version (see
/// the file's keys for units). Deterministic, pretty-printed, ends in "\n".
/// lp and combined are null when the pipeline stopped before the LP (no usable sample).
[[nodiscard]] std::string design_json(const SpecFile& spec, const DesignResult& result,
                                      const std::string& tool_version,
                                      const VerificationReport* verification = nullptr);

/// report.md (GitHub Markdown): the answers side by side (with generation or a structured
/// gain), plant, samples, the spec table in the layout of the paper's
/// Table III, how each measure is computed, lambda and the LP outcome, K* and its exact check,
/// the verdict, notes, figures (`figure_files` are names relative to the report, embedded as
/// images), how to reproduce, the comparison with the paper's Table III (frenet_error plants)
/// and the spec file's text.
[[nodiscard]] std::string report_markdown(const SpecFile& spec, const DesignResult& result,
                                          const OutputOptions& options,
                                          const std::vector<std::string>& figure_files,
                                          const VerificationReport* verification = nullptr);

/// gains.json: K* continuous (A, B, C, D) and ZOH-discrete (Ad, Bd, Cd, Dd, sample_time s),
/// the names and units of its inputs (y) and outputs (u), and the sign convention u = K y.
/// @throws InputError if the result holds no K* (the pipeline stopped before it).
[[nodiscard]] std::string gains_json(const SpecFile& spec, const DesignResult& result);

/// gains.h: a C99 header (compiles with -std=c99 -Wall -Wextra -Werror) with CCS_KSTAR_NX,
/// _NY, _NU, the sample time and the row-major arrays of K* (discrete Ad, Bd, Cd, Dd and the
/// continuous A, B, C, D; the state arrays are omitted when K* is static, NX = 0), plus
/// ccs_kstar_step(), one servo tick x[k+1] = Ad x[k] + Bd y[k], u[k] = Cd x[k] + Dd y[k].
/// The header is printable ASCII: the design, channel and unit names and the spec path appear
/// in its comments only, escaped so that no bytes of theirs can end a comment or form a
/// trigraph or line splice (gains.json keeps them as they are).
/// @throws InputError if the result holds no K*; NumericalError if K* has non-finite entries.
[[nodiscard]] std::string gains_header(const SpecFile& spec, const DesignResult& result);

}  // namespace ccs

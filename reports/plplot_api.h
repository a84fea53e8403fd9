#pragma once
// Internal to reports/: PLplot reached through dlopen on first use instead of linked, so that
// `synthesize` does not load PLplot and its ten dependencies at start-up (1.8 ms of an empty
// program's start on the development host, BENCHMARKS.md) but on the figures' warm-up thread
// while the design runs, and not at all when no figure is drawn.
//
// The figures include reports/plplot_names.h instead of <plplot.h>: the PLplot names they use
// (plline, plbox, ...) then call through the loaded library's functions, with PLplot's own
// declarations as types.

#include <plplot.h>

namespace ccs::reports_detail {

// Every PLplot function the figures call, by its exported name (plplot.h maps most plxxx names
// to c_plxxx).
// clang-format off
#define CCS_PLPLOT_FUNCTIONS(X) \
  X(c_pladv) \
  X(c_plbox) \
  X(c_plbox3) \
  X(c_plcol0) \
  X(c_plend1) \
  X(c_plfontld) \
  X(c_plinit) \
  X(c_pllab) \
  X(c_pllegend) \
  X(c_plline) \
  X(c_plline3) \
  X(c_pllsty) \
  X(c_plmtex) \
  X(c_plscmap0) \
  X(c_plsdev) \
  X(c_plspage) \
  X(c_plssub) \
  X(c_plstring) \
  X(c_plvpor) \
  X(c_plw3d) \
  X(c_plwidth) \
  X(c_plwind) \
  X(plsabort) \
  X(plsexit) \
  X(plsfile)
// clang-format on

struct PlplotApi {
#define CCS_PLPLOT_POINTER(name) decltype(&::name) name = nullptr;
  CCS_PLPLOT_FUNCTIONS(CCS_PLPLOT_POINTER)
#undef CCS_PLPLOT_POINTER
};

/// PLplot's functions, loaded on the first call (thread-safe; later calls cost an atomic load).
/// @throws NumericalError naming the library and the loader's message if PLplot cannot be
/// loaded or lacks a function (a broken installation: scripts/install-deps.sh installs it).
/// The failure is remembered: every later call throws the same error.
[[nodiscard]] const PlplotApi& plplot();

}  // namespace ccs::reports_detail

// PLplot loaded with dlopen on first use (see plplot_api.h for why).

#include "reports/plplot_api.h"

#include <dlfcn.h>
#include <fmt/format.h>

#include <mutex>
#include <string>

#include "plant_models/errors.h"
#include "reports/reports.h"

#if !defined(CCS_PLPLOT_SONAME) || !defined(CCS_PLPLOT_PATH)
#error \
    "CCS_PLPLOT_SONAME (PLplot's shared library, e.g. libplplot.so.17) is set by reports/CMakeLists.txt"
#endif

namespace ccs::reports_detail {

namespace {

struct Loaded {
  PlplotApi api;
  std::string error;  // empty if loaded
};

Loaded load() {
  Loaded out;
  // The copy the build found (its folder, as a linked library's RPATH would give it), else the
  // SONAME wherever the dynamic loader finds it. RTLD_LOCAL: PLplot's drivers (svg.so) list the
  // library as a dependency themselves.
  void* lib = ::dlopen(CCS_PLPLOT_PATH, RTLD_NOW | RTLD_LOCAL);
  if (lib == nullptr) lib = ::dlopen(CCS_PLPLOT_SONAME, RTLD_NOW | RTLD_LOCAL);
  if (lib == nullptr) {
    const char* why = ::dlerror();
    out.error = fmt::format(
        "figures: PLplot ({}) cannot be loaded: {}; install it (scripts/install-deps.sh) or set "
        "[outputs] figures = false",
        CCS_PLPLOT_SONAME, why ? why : "no message");
    return out;
  }
  // Kept loaded for the life of the process: PLplot's drivers and state stay valid.
#define CCS_PLPLOT_RESOLVE(name)                                                            \
  if (out.error.empty()) {                                                                  \
    out.api.name = reinterpret_cast<decltype(&::name)>(::dlsym(lib, #name));                \
    if (out.api.name == nullptr)                                                            \
      out.error =                                                                           \
          fmt::format("figures: PLplot ({}) has no function {}", CCS_PLPLOT_SONAME, #name); \
  }
  CCS_PLPLOT_FUNCTIONS(CCS_PLPLOT_RESOLVE)
#undef CCS_PLPLOT_RESOLVE
  return out;
}

}  // namespace

const PlplotApi& plplot() {
  static const Loaded loaded = load();  // thread-safe initialization, once
  if (!loaded.error.empty()) throw NumericalError(loaded.error);
  return loaded.api;
}

}  // namespace ccs::reports_detail

namespace ccs {

void require_figures() { (void)reports_detail::plplot(); }

}  // namespace ccs

// toml++'s implementation, compiled once into ccs_specs (toml++'s "compiled library" mode:
// every other file includes the headers with TOML_HEADER_ONLY=0, the CMake target ccs_toml).
// The programs then load no libtomlplusplus.so and, with no C++ shared library left, link the
// C++ runtime statically (CMakeLists.txt, ccs_static_runtime_programs). In the fuzz build the
// parser is instrumented with the rest, so the fuzzer sees inside it.
#define TOML_IMPLEMENTATION
#include <toml++/toml.h>

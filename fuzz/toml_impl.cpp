// The toml++ implementation, compiled into the fuzz targets with their coverage and sanitizer
// instrumentation (see fuzz/CMakeLists.txt for why).
#define TOML_IMPLEMENTATION
#include <toml++/toml.h>

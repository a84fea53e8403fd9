cmake_minimum_required(VERSION 3.25)
project(ccsynth VERSION 0.1.0 LANGUAGES C CXX)

# Convex-combination controller synthesis toolkit. Each top-level folder is one library
# target; dependencies flow one way: apps -> reports -> synthesis -> {lp, specs, lqr} -> plant_models.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The libraries are static and also linked into the Python module (python/), a shared object.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(CCS_BUILD_TESTS "Build the Catch2 test suite" ON)
option(CCS_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(CCS_SANITIZE "Instrument everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(CCS_BUILD_FUZZERS "Build the libFuzzer targets in fuzz/ (needs clang)" OFF)

add_compile_options(-Wall -Wextra -Wpedantic)
# Every C++ function starts on a cache line (64 bytes; the default places them on 16): the hot
# loops' placement then no longer moves with unrelated code. Measured (BENCHMARKS.md,
# twenty-first session): two builds whose only difference was an inline header ran the whole
# default spec 4 % apart in CPU time; with this flag both sources ran alike, 5-7 % faster than
# either without it, at 0.9 % more text.
add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-falign-functions=64>)
# Both set before any target exists, so that every library, test and app is instrumented (the
# Fortran/LAPACK/SLICOT/Clp system libraries are not: their memory is invisible to ASan).
if(CCS_SANITIZE)
  # No recovery: a UBSan report fails the test instead of scrolling past in its log.
  set(ccs_sanitize_flags -fsanitize=address,undefined -fno-omit-frame-pointer
                         -fno-sanitize-recover=undefined)
  add_compile_options(${ccs_sanitize_flags})
  add_link_options(${ccs_sanitize_flags})
endif()
if(CCS_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "CCS_BUILD_FUZZERS needs clang (libFuzzer): configure with CXX=clang++")
  endif()
  # Coverage feedback from the code under test, not only from the fuzz target itself.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(LAPACK REQUIRED)
find_package(tomlplusplus REQUIRED)
# toml++ from Debian's headers with its implementation compiled once, in ccs_specs
# (specs/toml_impl.cpp defines TOML_IMPLEMENTATION), instead of libtomlplusplus.so: see the
# static runtime below. The same headers and configuration macros as the shared library.
# fmt from Debian's headers with its compiled part built once (support/fmt_impl.cpp) instead of
# libfmt.so, for the same reason.
get_target_property(ccs_fmt_include fmt::fmt INTERFACE_INCLUDE_DIRECTORIES)
add_library(ccs_fmt STATIC support/fmt_impl.cpp)
target_include_directories(ccs_fmt SYSTEM PUBLIC ${ccs_fmt_include})
# support/'s headers (async_signals.h, heap_pages.h): header-only, for whatever links this.
add_library(ccs_support INTERFACE)
target_include_directories(ccs_support INTERFACE ${PROJECT_SOURCE_DIR})
get_target_property(ccs_toml_include tomlplusplus::tomlplusplus INTERFACE_INCLUDE_DIRECTORIES)
add_library(ccs_toml INTERFACE)
target_include_directories(ccs_toml SYSTEM INTERFACE ${ccs_toml_include})
target_compile_definitions(ccs_toml INTERFACE TOML_HEADER_ONLY=0)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CLP REQUIRED IMPORTED_TARGET clp)
find_library(SLICOT_LIBRARY NAMES slicot REQUIRED)
# PLplot's own CMake package references Tcl/Tk files Debian ships separately; pkg-config is reliable.
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot)
# The figures load PLplot with dlopen on first use (reports/plplot_api.h), by its SONAME: read
# here from the library pkg-config found; the figures load that file, else the SONAME wherever
# the dynamic loader finds it.
find_library(CCS_PLPLOT_LIBRARY NAMES plplot HINTS ${PLPLOT_LIBRARY_DIRS} REQUIRED)
execute_process(COMMAND ${CMAKE_OBJDUMP} -p ${CCS_PLPLOT_LIBRARY} OUTPUT_VARIABLE ccs_plplot_dyn
                RESULT_VARIABLE ccs_objdump_rc ERROR_QUIET)
string(REGEX MATCH "SONAME[ \t]+([^ \t\r\n]+)" ccs_plplot_soname_line "${ccs_plplot_dyn}")
if(NOT ccs_objdump_rc EQUAL 0 OR NOT CMAKE_MATCH_1)
  message(FATAL_ERROR "cannot read the SONAME of ${CCS_PLPLOT_LIBRARY} with ${CMAKE_OBJDUMP}")
endif()
set(CCS_PLPLOT_SONAME "${CMAKE_MATCH_1}")
message(STATUS "PLplot for the figures: ${CCS_PLPLOT_SONAME} (loaded on first use)")
# SHA-256 of the spec and of every output (design.json, the output manifest): Nettle.
pkg_check_modules(NETTLE REQUIRED IMPORTED_TARGET nettle)
# NLopt (Subplex): the weight searches of generated samples ([samples] generate).
find_package(NLopt REQUIRED)
# Open MPI: the campaign across ranks (apps/mpi_plugin.cpp, a plugin synthesize loads only
# under mpirun; the library targets do not link it).
find_package(MPI REQUIRED COMPONENTS C)
# The Python module ccsynth (python/): pybind11 and numpy from Debian, for Debian's python3
# (a python3 earlier on PATH, e.g. pyenv's, has no Debian numpy).
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# Start-up of the command-line programs (issue 8 measures the whole process): executables link
# the static archives of SLICOT, LAPACK, BLAS, Clp, CoinUtils and Nettle that Debian's -dev
# packages ship, which saves the dynamic loading and relocation of six libraries per run
# (BENCHMARKS.md); the Python module, a shared object, links the shared libraries. The choice
# is made per linking target ($<TARGET_PROPERTY:TYPE> of the target being linked).
option(CCS_STATIC_SOLVERS "Link the solver libraries' static archives into executables" ON)
set(ccs_static_archives TRUE)
foreach(lib slicot lapack blas ClpSolver Clp CoinUtils nettle)
  find_library(CCS_${lib}_ARCHIVE NAMES lib${lib}.a)
  if(NOT CCS_${lib}_ARCHIVE)
    set(ccs_static_archives FALSE)
  endif()
endforeach()
# CoinUtils' compression libraries (bzip2, zlib) statically too where their archives exist: two
# shared libraries fewer to load at every start; otherwise the shared ones.
foreach(lib bz2 z)
  find_library(CCS_${lib}_ARCHIVE NAMES lib${lib}.a)
  if(CCS_${lib}_ARCHIVE)
    set(ccs_${lib}_link "${CCS_${lib}_ARCHIVE}")
  else()
    set(ccs_${lib}_link ${lib})
  endif()
endforeach()
if(CCS_STATIC_SOLVERS AND ccs_static_archives)
  set(ccs_static_link "$<STREQUAL:$<TARGET_PROPERTY:TYPE>,EXECUTABLE>")
else()
  set(ccs_static_link "0")
endif()
# The C++ runtime statically too: with fmt's compiled part (support/fmt_impl.cpp, ccs_fmt) and
# toml++'s implementation (specs/toml_impl.cpp, toml++'s own "compiled library" mode) built in,
# no shared library synthesize loads on a plain run is C++ (NLopt, PLplot and its dependencies
# are C), so libstdc++ and libgcc_s need not be loaded and relocated at every start (with the
# Fortran runtime, ~3 ms of the paper's case, BENCHMARKS.md). Only for synthesize
# (ccs_static_runtime_programs below): the tests, the benchmarks and pkm-model link C++ shared
# libraries (Google Benchmark, MuJoCo), and two copies of the C++ runtime in one process must
# not meet, so they keep the shared one. The MPI plugin synthesize loads under mpirun uses no
# C++ runtime (apps/CMakeLists.txt). The Fortran runtime's archives (libgfortran, libquadmath: C
# ABI) follow the static solver archives on the link line, but nothing is taken from them: the
# one routine the solvers call is the project's (plant_models/fortran_strings.cpp, which says why).
execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libgfortran.a
                OUTPUT_VARIABLE CCS_gfortran_ARCHIVE OUTPUT_STRIP_TRAILING_WHITESPACE)
execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libquadmath.a
                OUTPUT_VARIABLE CCS_quadmath_ARCHIVE OUTPUT_STRIP_TRAILING_WHITESPACE)
if(IS_ABSOLUTE "${CCS_gfortran_ARCHIVE}" AND EXISTS "${CCS_gfortran_ARCHIVE}"
   AND IS_ABSOLUTE "${CCS_quadmath_ARCHIVE}" AND EXISTS "${CCS_quadmath_ARCHIVE}")
  set(ccs_fortran_runtime "${CCS_gfortran_ARCHIVE};${CCS_quadmath_ARCHIVE}")
else()
  set(ccs_fortran_runtime gfortran)
endif()
function(ccs_static_runtime_programs)
  if(CCS_STATIC_SOLVERS AND ccs_static_archives AND NOT CCS_SANITIZE)
    foreach(t ${ARGN})
      target_link_options(${t} PRIVATE -static-libstdc++ -static-libgcc)
    endforeach()
  endif()
endfunction()
# SLICOT with LAPACK and BLAS.
add_library(ccs_slicot INTERFACE)
target_link_libraries(ccs_slicot INTERFACE
  "$<IF:${ccs_static_link},${CCS_slicot_ARCHIVE};${CCS_lapack_ARCHIVE};${CCS_blas_ARCHIVE};${ccs_fortran_runtime},${SLICOT_LIBRARY};LAPACK::LAPACK>")
# Clp (its headers from pkg-config either way); LAPACK and BLAS through ccs_slicot, so that
# they follow Clp on the link line.
add_library(ccs_clp INTERFACE)
target_include_directories(ccs_clp INTERFACE ${CLP_INCLUDE_DIRS})
target_link_libraries(ccs_clp INTERFACE
  "$<IF:${ccs_static_link},${CCS_ClpSolver_ARCHIVE};${CCS_Clp_ARCHIVE};${CCS_CoinUtils_ARCHIVE};${ccs_bz2_link};${ccs_z_link};m,PkgConfig::CLP>"
  ccs_slicot)
add_library(ccs_nettle INTERFACE)
target_include_directories(ccs_nettle INTERFACE ${NETTLE_INCLUDE_DIRS})
target_link_libraries(ccs_nettle INTERFACE
  "$<IF:${ccs_static_link},${CCS_nettle_ARCHIVE},PkgConfig::NETTLE>")

add_subdirectory(plant_models)
add_subdirectory(trajectories)
add_subdirectory(control)
add_subdirectory(verification)
add_subdirectory(cross_check)
add_subdirectory(lqr)
add_subdirectory(specs)
add_subdirectory(lp)
add_subdirectory(synthesis)
add_subdirectory(reports)
add_subdirectory(apps)
add_subdirectory(python)

if(CCS_BUILD_TESTS)
  enable_testing()
  find_package(Catch2 2 REQUIRED)
  add_subdirectory(tests)
endif()
if(CCS_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(CCS_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

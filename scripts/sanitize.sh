#!/usr/bin/env bash
# Builds the project and its test suite with AddressSanitizer + UndefinedBehaviorSanitizer
# (CCS_SANITIZE=ON, the default compiler) in build-asan/ and runs every test there.
# Extra arguments go to ctest, e.g. `bash scripts/sanitize.sh -R 'specs: '`.
# The system Fortran/LAPACK/SLICOT/Clp libraries are not instrumented: ASan sees their heap
# blocks but not their accesses.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
# RelWithDebInfo: optimized as the shipped build (so the heavy tests stay affordable) but with
# line numbers in the sanitizer stacks. The benchmarks are never run under a sanitizer.
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCCS_SANITIZE=ON \
  -DCCS_BUILD_BENCH=OFF >/dev/null
cmake --build build-asan -j "$(nproc)"
# Leaks are errors; a UBSan report stops the test (and fails it) with its stack.
export ASAN_OPTIONS="detect_leaks=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
# Three passes, because two kinds of test need their own settings:
# - MPI (mpirun): Open MPI frees nothing of what MPI_Init_thread and MPI_Finalize allocate, so its
#   libraries' leaks are suppressed (scripts/lsan.supp); the suppressions need whole stacks
#   (fast_unwind_on_malloc=0: Open MPI has no frame pointers), too slow for every test.
# - Python: the interpreter is not instrumented, so the ASan runtime (and libstdc++, whose
#   __cxa_throw ASan intercepts) is preloaded, and leak checking is off (the interpreter's own
#   memory at exit); the module's code runs instrumented.
fail=0
ctest --test-dir build-asan --output-on-failure --no-tests=error -j "$(nproc)" \
  -E 'mpirun|^python: ' "$@" || fail=1
ASAN_OPTIONS="$ASAN_OPTIONS:fast_unwind_on_malloc=0" \
  LSAN_OPTIONS="suppressions=$PWD/scripts/lsan.supp${LSAN_OPTIONS:+:$LSAN_OPTIONS}" \
  ctest --test-dir build-asan --output-on-failure --no-tests=ignore -R 'mpirun' "$@" || fail=1
LD_PRELOAD="$(gcc -print-file-name=libasan.so) $(gcc -print-file-name=libstdc++.so)" \
  ASAN_OPTIONS="$ASAN_OPTIONS:detect_leaks=0" \
  ctest --test-dir build-asan --output-on-failure --no-tests=ignore -R '^python: ' "$@" || fail=1
exit "$fail"

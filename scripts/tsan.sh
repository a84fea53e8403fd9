#!/usr/bin/env bash
# ThreadSanitizer on the threaded part of the pipeline: run_design evaluates its samples, K*'s
# specs and the servo sweep on several threads (synthesis/design.cpp, for_each_index_parallel).
# Builds test_synthesis with -fsanitize=thread in build-tsan/ and runs it; any report fails.
# The system Fortran/LAPACK/SLICOT/Clp libraries are not instrumented.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS="-fsanitize=thread -fno-omit-frame-pointer" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" -DCCS_BUILD_BENCH=OFF >/dev/null
cmake --build build-tsan -j "$(nproc)" --target test_synthesis
export TSAN_OPTIONS="halt_on_error=1${TSAN_OPTIONS:+:$TSAN_OPTIONS}"
build-tsan/tests/test_synthesis "$@"

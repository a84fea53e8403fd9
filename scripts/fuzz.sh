#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ (clang++, ASan + UBSan) in build-fuzz/ and runs each for
# N executions (default 1000000), seeded with examples/*.toml copied into a scratch corpus
# (build-fuzz/corpus/TARGET/, which keeps growing across runs; examples/ is only read).
#
#   bash scripts/fuzz.sh [N] [TARGET...]
#     TARGET: fuzz_spec_loader (ccs::parse_spec) and fuzz_spec_check (what `synthesize --check`
#     runs); default both. Extra libFuzzer flags: FUZZ_FLAGS="-jobs=2 ...".
#
# A crash, sanitizer report, leak, timeout or out-of-memory stops a target's run, leaves the
# input in build-fuzz/artifacts/TARGET/ and makes this script exit non-zero. Replay an input
# with `build-fuzz/fuzz/TARGET FILE`, then add it to tests/specs/test_fuzz_regressions.cpp.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-1000000}"
if [ "$#" -gt 0 ]; then shift; fi
targets=("$@")
[ "${#targets[@]}" -gt 0 ] || targets=(fuzz_spec_loader fuzz_spec_check)
bash scripts/install-deps.sh --fuzz
# The tests and benchmarks are not built here: the fuzz build instruments everything for
# libFuzzer's coverage feedback, which only the fuzz targets link a runtime for.
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DCCS_BUILD_FUZZERS=ON -DCCS_SANITIZE=ON -DCCS_BUILD_TESTS=OFF -DCCS_BUILD_BENCH=OFF >/dev/null
cmake --build build-fuzz -j "$(nproc)" --target "${targets[@]}"
export ASAN_OPTIONS="detect_leaks=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
seeds=build-fuzz/seeds
rm -rf "$seeds"
mkdir -p "$seeds"
cp examples/*.toml "$seeds/"
status=0
for target in "${targets[@]}"; do
  corpus="build-fuzz/corpus/$target"
  artifacts="build-fuzz/artifacts/$target"
  mkdir -p "$corpus" "$artifacts"
  echo "== $target: $runs runs, corpus $corpus, artifacts $artifacts/"
  # New inputs go to the first corpus directory only; the seeds are read, never written.
  # shellcheck disable=SC2086  # FUZZ_FLAGS is a list of flags
  "build-fuzz/fuzz/$target" -runs="$runs" -max_len=65536 -timeout=10 -rss_limit_mb=4096 \
    -dict=fuzz/spec.dict -artifact_prefix="$artifacts/" -print_final_stats=1 ${FUZZ_FLAGS:-} \
    "$corpus" "$seeds" || status=$?
done
if [ "$status" -ne 0 ]; then
  echo "fuzz: a target failed (exit $status); inputs in build-fuzz/artifacts/" >&2
fi
exit "$status"

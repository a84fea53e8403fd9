#!/usr/bin/env bash
# Main job: installs, builds and runs `synthesize` on the shipped default spec
# (examples/mmt_3pprs_generated.toml: the paper's case, then generated samples, exact lambda and
# a diagonal PD gain, all verified on the nonlinear machine); the report lands in
# out/mmt_3pprs_generated/report.md.
# Exit code: synthesize's (0 all specs met, 1 not met, 2 bad input, 3 numerical failure).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
./build/apps/synthesize examples/mmt_3pprs_generated.toml -o out/mmt_3pprs_generated "$@"

#!/usr/bin/env bash
# Main job: installs, builds and runs `synthesize` on the shipped default spec
# (examples/mmt_3pprs.toml); the report lands in out/mmt_3pprs/report.md.
# Exit code: synthesize's (0 all specs met, 1 not met, 2 bad input, 3 numerical failure).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
./build/apps/synthesize examples/mmt_3pprs.toml -o out/mmt_3pprs "$@"

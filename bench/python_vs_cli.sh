#!/usr/bin/env bash
# Issue 10's performance target: importing ccsynth and running the default spec with the
# verification off from Python costs at most 10 % more than the CLI doing the same (same
# outputs on disk, figures on). Medians of N runs of each, whole processes, interleaved.
#   bash bench/python_vs_cli.sh [N] [SPEC]
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-5}
spec=${2:-examples/mmt_3pprs_generated.toml}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cli=() py=()
for i in $(seq "$n"); do
  t0=$(date +%s.%N)
  ./build/apps/synthesize "$spec" -o "$out/cli$i" --quiet --no-verify || true
  t1=$(date +%s.%N)
  PYTHONPATH=build/python /usr/bin/python3 -c \
    "import ccsynth; ccsynth.synthesize('$spec', verify=False, output_dir='$out/py$i')"
  t2=$(date +%s.%N)
  cli+=("$(echo "$t1 - $t0" | bc)") py+=("$(echo "$t2 - $t1" | bc)")
done
median() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
c=$(median "${cli[@]}") p=$(median "${py[@]}")
echo "spec $spec, $n runs each: CLI median ${c} s, Python median ${p} s, ratio $(echo "scale=4; $p / $c" | bc)"

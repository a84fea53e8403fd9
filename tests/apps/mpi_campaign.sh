#!/usr/bin/env bash
# `mpirun -n 2 synthesize --campaign N` writes the same outputs as the one-process run
# (issue 11, item 2): design.json and report.md byte for byte, every figure too. Both runs
# use the same command line in their own folder, so that the report's "How to reproduce"
# agrees. Usage: mpi_campaign.sh SYNTHESIZE_EXE SOURCE_DIR WORK_DIR [MPIEXEC]
set -euo pipefail
exe=$1 src=$2 work=$3 mpiexec=${4:-mpirun}
rm -rf "$work" && mkdir -p "$work/serial" "$work/mpi"
# The paper's case, on a 0.3 s stretch of its path without the studies, plus a campaign that
# draws masses, spindle speed, delay and payload.
spec="$work/campaign.toml"
sed -e 's/^duration_s = 4.0/duration_s = 0.3/' \
    -e 's/^spindle_sweep_rpm = .*/spindle_sweep_rpm = []\npath = false\ngyro = false\ncircular_vs_true = false\ncontour_vs_axial = false\ntable_v = false/' \
    "$src/examples/mmt_3pprs.toml" > "$spec"
sed -i 's/^singularity = "refuse"/singularity = "refuse"\ncompare_samples = false/' "$spec"
cat >> "$spec" <<'TOML'

[campaign]
seed = 4
duration_s = 0.05
mass_spread = 0.05
spindle_rpm = [150000, 250000]
delay_probability = 0.3
payload_kg = [0.0, 0.02]
compare = true
TOML
# Root in a container: Open MPI refuses to run as root unless told that it is meant.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# One slot per rank whatever the machine reports, no network interfaces needed beyond loopback.
export OMPI_MCA_rmaps_base_oversubscribe=1 OMPI_MCA_btl=self,vader
set +e
(cd "$work/serial" && "$exe" "$spec" --campaign 7 -o out --quiet)
rc_serial=$?
(cd "$work/mpi" && "$mpiexec" -n 2 "$exe" "$spec" --campaign 7 -o out --quiet)
rc_mpi=$?
set -e
echo "exit codes: serial $rc_serial, mpirun -n 2: $rc_mpi"
[ "$rc_serial" = "$rc_mpi" ] || { echo "FAIL: exit codes differ"; exit 1; }
[ "$rc_serial" -le 1 ] || { echo "FAIL: the run failed"; exit 1; }
grep -q '^### Monte-Carlo campaign' "$work/serial/out/report.md" || { echo "FAIL: no campaign section"; exit 1; }
grep -q '"results"' "$work/serial/out/design.json" || { echo "FAIL: no campaign in design.json"; exit 1; }
n=$(python3 -c "import json,sys; print(len(json.load(open(sys.argv[1]))['verification']['campaign']['results']))" "$work/serial/out/design.json")
[ "$n" = 7 ] || { echo "FAIL: $n draws in design.json, 7 asked"; exit 1; }
# report.md states the wall time of some steps ("(1 evaluations, 0.005 s)"), which differs
# between any two runs: those are masked; everything else must be identical.
mask() { sed -E 's/[0-9]+(\.[0-9]+)? s\)/<time> s)/g' "$1"; }
for f in $(cd "$work/serial/out" && ls); do
  if [ "$f" = report.md ]; then
    diff <(mask "$work/serial/out/$f") <(mask "$work/mpi/out/$f") || { echo "FAIL: $f differs"; exit 1; }
  else
    cmp "$work/serial/out/$f" "$work/mpi/out/$f" || { echo "FAIL: $f differs"; exit 1; }
  fi
done
echo "identical: $(cd "$work/serial/out" && ls | tr '\n' ' ')"

# More ranks than a fair share (3 ranks, 2 draws: one rank has none) gives the same design.json.
mkdir -p "$work/serial2" "$work/mpi3"
(cd "$work/serial2" && "$exe" "$spec" --campaign 2 -o out --quiet) || true
(cd "$work/mpi3" && "$mpiexec" -n 3 "$exe" "$spec" --campaign 2 -o out --quiet) || true
cmp "$work/serial2/out/design.json" "$work/mpi3/out/design.json" || { echo "FAIL: 3 ranks, 2 draws differ"; exit 1; }
# A bad spec under mpirun: exit 2 like the one-process run, and no rank left waiting.
printf '[design]\nname = "x"\nbogus = 1\n' > "$work/bad.toml"
set +e
"$mpiexec" -n 2 "$exe" "$work/bad.toml" --campaign 2 -o "$work/badout" --quiet 2>/dev/null
rc_bad=$?
set -e
[ "$rc_bad" = 2 ] || { echo "FAIL: a bad spec under mpirun exits $rc_bad, not 2"; exit 1; }
[ ! -e "$work/badout" ] || { echo "FAIL: a bad spec wrote outputs"; exit 1; }
echo "3 ranks with 2 draws: identical; bad spec under mpirun: exit 2, nothing written"

#!/usr/bin/env python3
"""Whole-process wall time of several `synthesize` builds, interleaved (issue 8's measure).

    python3 bench/process_ab.py SPEC RUNS BINARY [BINARY ...]

Runs `BINARY SPEC -o DIR --quiet --no-verify` RUNS times for each binary in turn (so that a
load change on a shared host hits them alike) and prints each one's median and first quartile.
"""
import statistics
import subprocess
import sys
import tempfile
import time


def main() -> int:
    if len(sys.argv) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    spec, runs, binaries = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    times = {b: [] for b in binaries}
    with tempfile.TemporaryDirectory() as out:
        for _ in range(runs):
            for b in binaries:
                t = time.perf_counter()
                rc = subprocess.run([b, spec, "-o", out + "/o", "--quiet", "--no-verify"]).returncode
                times[b].append(time.perf_counter() - t)
                if rc not in (0, 1):  # 0 meets, 1 does not: both wrote the outputs
                    print(f"{b} exited with {rc}: not a timing", file=sys.stderr)
                    return 1
    for b in binaries:
        ts = sorted(times[b])
        print(f"{b}: wall median {1e3 * statistics.median(ts):.1f} ms, "
              f"first quartile {1e3 * ts[len(ts) // 4]:.1f} ms ({runs} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Design, simulate and plot from Python, as a notebook would (run it cell by cell, or whole).

    PYTHONPATH=build/python python3 examples/python/design_and_simulate.py [--output DIR]

1. designs the paper's case (examples/mmt_3pprs.toml) with ccsynth.synthesize;
2. prints the spec table of the samples and of K*, normalized by the thresholds;
3. simulates K* on the nonlinear 3-PPRS machine along the verification path;
4. plots the normalized spec values, the true and the estimated contour error, and the tool
   path in 3-D, into DIR (PNG files; matplotlib's Agg backend, no display needed).
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")  # headless: CI has no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ccsynth  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]

# %% 1. Design
parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--output", default="out/python_example", help="folder for the figures")
parser.add_argument("--duration", type=float, default=1.0, help="simulated machine time (s)")
args = parser.parse_args()
out = pathlib.Path(args.output)
out.mkdir(parents=True, exist_ok=True)

spec = ROOT / "examples" / "mmt_3pprs.toml"
design = ccsynth.synthesize(spec, verify=False)
print(design.verdict)

# %% 2. The spec table, normalized by the thresholds (<= 1: met)
names = design.spec_names
alpha = design.thresholds
rows = {s["name"]: np.asarray(s["values"]) / alpha for s in design.samples if s["usable"]}
rows["K*"] = np.asarray(design.exact) / alpha
width = max(len(n) for n in names)
print(" " * 6 + " ".join(f"{n:>{width}}" for n in names))
for label, v in rows.items():
    print(f"{label:>5} " + " ".join(f"{x:>{width}.4f}" for x in v))
print("lambda:", np.round(design.lambda_, 6))

# %% 3. K* on the nonlinear machine (the spec's [verification] path and machine)
run = ccsynth.simulate(spec, design=design, duration_s=args.duration)
tr = run.trace  # numpy views into the simulation's trace
print(f"simulated {tr['t'][-1]:.3f} s: {run.status}, max true contour error "
      f"{run.max_contour_error_true * 1e9:.1f} nm, max true lag {run.max_lag_error_true * 1e9:.1f} nm")

# %% 4. Figures
fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
markers = ["o", "s", "^", "v", "D", "P", "X"]
x = np.arange(len(names))
for i, (label, v) in enumerate(rows.items()):
    ax.plot(x, v, linestyle="none", marker=markers[i % len(markers)], markersize=8,
            label=label, markerfacecolor="none" if label != "K*" else None)
ax.axhline(1.0, color="k", linewidth=1.0, linestyle="--", label="threshold")
ax.set_yscale("log")
ax.set_xticks(x, names, rotation=30, ha="right")
ax.set_ylabel("value / threshold")
ax.set_title("Spec values of the samples and of K* (continuous loop)")
ax.legend(ncols=4, fontsize="small")
fig.savefig(out / "spec_values.png", dpi=120)

fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
ax.plot(tr["t"], tr["contour_true"] * 1e9, label="true (closest point on the path)")
ax.plot(tr["t"], tr["contour_estimated"] * 1e9, "--", label="estimated (circular approximation)")
ax.set_xlabel("t (s)")
ax.set_ylabel("contour error (nm)")
ax.set_title("K* on the nonlinear machine")
ax.legend()
fig.savefig(out / "contour_error.png", dpi=120)

fig = plt.figure(figsize=(6, 6), layout="constrained")
ax = fig.add_subplot(projection="3d")
p_ref, p = tr["x_ref"][:, :3] * 1e3, tr["x"][:, :3] * 1e3
ax.plot(p_ref[:, 0], p_ref[:, 1], p_ref[:, 2], label="reference")
ax.plot(p[:, 0], p[:, 1], p[:, 2], "--", label="tool (K*)")
ax.set_xlabel("x (mm)")
ax.set_ylabel("y (mm)")
ax.set_zlabel("z (mm)")
ax.set_title("Tool path")
ax.legend()
fig.savefig(out / "tool_path_3d.png", dpi=120)

print("figures:", ", ".join(str(out / f) for f in
                            ("spec_values.png", "contour_error.png", "tool_path_3d.png")))
if run.status != "completed":
    raise SystemExit(f"the simulation stopped: {run.message}")

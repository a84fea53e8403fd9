"""ccsynth: convex-combination controller synthesis from Python.

The same pipeline as the ``synthesize`` command (the C++ library, compiled into
``ccsynth._ccsynth``), with numpy arrays in and out:

* :func:`synthesize` -- spec file, TOML text or dict -> :class:`Design` (samples, spec
  values, lambda, K* continuous and discrete, verdicts, the nonlinear verification) and, when
  asked, the same outputs on disk as the CLI (report.md, design.json, gains.json, gains.h).
* the measures on any stable (A, B, C, D): :func:`h2`, :func:`hinf` (certified, with its
  bounded-real-lemma certificate), :func:`step_peak`, :func:`peak_to_peak`; the Riccati
  solvers :func:`care` and :func:`lqr`.
* the machine: :class:`Machine` (Table IV of the paper by default) with ``evaluate`` and
  ``forward_kinematics``; :func:`simulate` runs a spec's verification path on the nonlinear
  machine and returns the traces as numpy arrays (views, not copies).

Conventions, once: SI units throughout (m, rad, kg, s, N, N m). State space x' = A x + B u,
y = C x + D u (continuous), or x[k+1] = A x[k] + B u[k] with ``dt`` the sample time (s).
The paper's controller convention is u = K y (Fig. 3, Eq. 47): the Frenet error plant has
eps'' = -u + d. LQR is u = -K x (python-control's sign). Errors: bad input raises
:class:`InputError` (a ValueError), a solver that fails its own check raises
:class:`NumericalError` (a RuntimeError), with the library's messages.
"""

import os
import pathlib

from ._ccsynth import InputError, NumericalError, Machine, Run, Design, __version__
from . import _ccsynth

__all__ = [
    "InputError", "NumericalError", "Machine", "Run", "Design", "synthesize", "simulate",
    "h2", "hinf", "certify_hinf_bound", "step_peak", "peak_to_peak", "care", "lqr",
    "__version__",
]


def _spec_source(spec):
    """(text, name, is_path) for a path, a TOML string or a dict."""
    if isinstance(spec, dict):
        try:
            import tomli_w
        except ImportError as e:  # Debian: python3-tomli-w (scripts/install-deps.sh)
            raise InputError("a spec given as a dict needs the tomli_w package") from e
        return tomli_w.dumps(spec), "<dict>", False
    if isinstance(spec, os.PathLike):
        return os.fspath(spec), os.fspath(spec), True
    if isinstance(spec, str):
        # A TOML text has a newline or a '=' or a '['; a path has none of them.
        if "\n" in spec or "=" in spec or "[" in spec:
            return spec, "<string>", False
        return spec, spec, True
    raise InputError(
        f"spec must be a path, a TOML string or a dict, not {type(spec).__name__}")


def synthesize(spec, *, verify=True, output_dir=None, figures=True, campaign=None):
    """Run the whole pipeline on a design spec and return a :class:`Design`.

    spec: a path (str or pathlib.Path) to a TOML spec file, a TOML text, or a dict with the
    spec file's tables (see specs/spec_file.h for the schema). verify: run the spec's
    [verification] on the nonlinear machine (as ``synthesize`` does without --no-verify).
    output_dir: also write report.md, design.json, gains.json, gains.h (and the figures
    when ``figures``) there, atomically, as the CLI does; None writes nothing. campaign: N
    runs a Monte-Carlo campaign of N drawn machines after the verification (as ``synthesize
    --campaign N``; a spec's [campaign] table runs anyway); ``result.campaign`` is its summary
    (a dict: draws, passed, pass_rate_interval, meets_min_pass_rate, message and every draw's
    max_contour_error_true and max_lag_error_true in m), None without one.

    The result's ``verdict`` and ``meets_all`` are the design's (K* on the loop of the
    design's domain); ``verified`` is the nonlinear verification's (None when not run).
    ``design_json()`` gives design.json's text (``json.loads`` it for every number).
    Raises InputError for a bad spec (file, line and key in the message), NumericalError
    when a solver fails its own check. The GIL is released while the design runs.
    """
    text, name, is_path = _spec_source(spec)
    if campaign is not None and (isinstance(campaign, bool) or int(campaign) < 1):
        raise InputError(f"campaign: a number of draws >= 1, not {campaign!r}")
    return _ccsynth._synthesize(text, name, is_path, bool(verify),
                                "" if output_dir is None else os.fspath(output_dir),
                                bool(figures), 0 if campaign is None else int(campaign))


def simulate(spec=None, *, gain=None, design=None, duration_s=0.0, machine=0):
    """Simulate the verification path of a spec on the nonlinear machine; return a :class:`Run`.

    The controller is ``gain`` (3 x 6, u = K [eps; eps_dot] in the Frenet frame, the paper's
    Table II layout) or ``design``'s K* (its discrete form, as exported). ``spec`` (path,
    TOML text or dict) gives the path, the machines, sensors and servo rate; with a design
    and no spec, the design's own spec. duration_s <= 0 runs the whole path; machine picks
    the simulated machine (0: the plant of [verification.plant], 1: its mirror image).
    ``run.trace`` is a dict of numpy arrays viewing the recorded trace (1 kHz): t (s), x and
    x_ref (n x 6 poses, m and rad), eps (n x 3, m), contour_true, contour_estimated, lag,
    lag_true (m), tau_x, tau_qa (n x 6), tau_gyro (n x 3), sigma_min, spindle_speed (rad/s).
    The GIL is released while it runs.
    """
    if spec is None and design is None:
        raise InputError("simulate: give a spec or a design")
    text, name, is_path = ("", "", False) if spec is None else _spec_source(spec)
    return _ccsynth._simulate(text, name, is_path, gain, design, float(duration_s), int(machine))


def h2(A, B, C, D):
    """H2 norm of the stable continuous system (A, B, C, D), D = 0 (both Gramians, checked)."""
    return _ccsynth.h2(A, B, C, D)


def hinf(A, B, C, D, rel_tol=1e-10, dt=0.0):
    """Certified H-infinity norm of a stable system: dict with ``upper`` (certified by the
    bounded-real lemma, re-checked: ``certified``), ``lower`` (attained at
    ``peak_frequency`` rad/s, or rad/sample when dt > 0), and ``gap`` = upper/lower - 1 <=
    rel_tol. dt > 0: the discrete system of sample time dt (s), on the unit circle."""
    return _ccsynth.hinf(A, B, C, D, rel_tol, dt)


def certify_hinf_bound(A, B, C, D, gamma, discrete=False):
    """Whether ||H||_inf < gamma is proved by the bounded-real lemma (dict: holds, margin,
    error_bound, reason)."""
    return _ccsynth.certify_hinf_bound(A, B, C, D, gamma, discrete)


def step_peak(A, B, C, D, input_scale=None, rel_tol=1e-10):
    """Certified peak over t >= 0 of ||y(t)||_2 for the step u = input_scale (default all ones):
    dict with ``peak`` (attained at ``time`` s), ``upper`` (certified), ``final_value``."""
    import numpy as np
    scale = np.zeros(0) if input_scale is None else np.asarray(input_scale, dtype=float)
    return _ccsynth.step_peak(A, B, C, D, scale, rel_tol)


def peak_to_peak(A, B, C, D, rel_tol=1e-10):
    """Certified L-infinity-induced norm max_i sum_j (|D_ij| + ||h_ij||_1): dict with ``norm``
    (attained), ``upper`` (certified) and the ``output`` row attaining it."""
    return _ccsynth.peak_to_peak(A, B, C, D, rel_tol)


def care(A, B, Q, R):
    """Stabilizing solution of A'P + PA - PBR^-1B'P + Q = 0 (ordered Schur form, Newton
    refinement, residual checked): dict with P, K = R^-1 B'P, poles of A - BK,
    relative_residual, newton_steps."""
    return _ccsynth.care(A, B, Q, R)


def lqr(A, B, Q, R):
    """LQR gain for x' = Ax + Bu, u = -Kx, minimizing the integral of x'Qx + u'Ru (the sign of
    python-control's lqr); same dict as :func:`care`. For the paper's u = K y plants use
    K_paper = -K C_y^-1 (see lqr/lqr.h)."""
    return _ccsynth.lqr(A, B, Q, R)

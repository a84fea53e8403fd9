#!/usr/bin/python3
"""The random-spec stress run: valid `state_space` specs, generated and run through `synthesize`.

Each seed gives a spec (2-8 states: lightly damped, unstable, stiff, integrating modes mixed by
ill-conditioned similarities; scales 1e-7..1e7; SISO and MIMO; LQR, LQG, given and dynamic
samples; every measure; both design domains; sample generation, exact lambda and structured
gains at random). A first run with every threshold 1 calibrates the thresholds around the
samples' values; the second ("final") run is then checked for consistency (exit code against
meets_all, the verdicts against the values, the LP bound against K*'s exact values, ...).
Not run by the tests: a campaign over hundreds of specs takes 15-30 min on 2 cores, and what it
finds becomes regression tests (docs/open_findings/README.md).

usage: /usr/bin/python3 scripts/stress_specs.py gen SEED [OUT.toml]   # one spec (thresholds 1)
       /usr/bin/python3 scripts/stress_specs.py run FIRST COUNT       # generate, calibrate, run, check
       /usr/bin/python3 scripts/stress_specs.py check SPEC OUTDIR RC  # check one design.json
Environment: CCS_SYNTHESIZE (default build/apps/synthesize of this checkout), CCS_STRESS_DIR
(default /tmp/ccs_stress: cases/SEED/{calib,final}.toml and their outputs, results.jsonl).
scripts/stress_gaps.py then lists K*'s certified intervals wider than 5 %.
Needs python3-numpy and python3-scipy (scripts/install-deps.sh installs both).
"""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import scipy.linalg as sla

EXE = os.environ.get(
    "CCS_SYNTHESIZE",
    os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "build", "apps", "synthesize"))
HERE = os.environ.get("CCS_STRESS_DIR", "/tmp/ccs_stress")
SPEC_TOL = 1e-9
WIT_TOL = 1e-10


def lu(rng, a, b):
    return 10.0 ** rng.uniform(a, b)


def f(x):
    x = float(x)
    if x == 0.0:
        return "0.0"
    return repr(x)


def mat(M):
    M = np.atleast_2d(M)
    return "[" + ", ".join("[" + ", ".join(f(v) for v in row) + "]" for row in M) + "]"


def vec(v):
    return "[" + ", ".join(f(x) for x in v) + "]"


def names(lst):
    return "[" + ", ".join('"%s"' % s for s in lst) + "]"


# ---------------------------------------------------------------------------------------------
def build_A(rng, n, w0):
    blocks = []
    kinds = []
    left = n
    while left > 0:
        r = rng.random()
        if left >= 2 and r < 0.25:
            k = "damped"
        elif left >= 2 and r < 0.50:
            k = "light"
        elif left >= 2 and r < 0.56:
            k = "unstable_pair"
        elif left >= 2 and r < 0.62:
            k = "double_int"
        elif r < 0.75:
            k = "fast_real"
        elif r < 0.85:
            k = "slow_real"
        elif r < 0.93:
            k = "unstable_real"
        else:
            k = "integrator"
        wn = w0 * lu(rng, -1.5, 1.5)
        if k in ("damped", "light", "unstable_pair"):
            if k == "damped":
                z = rng.uniform(0.2, 0.95)
            elif k == "light":
                z = lu(rng, -4, -2)
            else:
                z = -lu(rng, -3, -1)
            s = -z * wn
            wd = wn * math.sqrt(1 - z * z)
            blocks.append(np.array([[s, wd], [-wd, s]]))
            left -= 2
        elif k == "double_int":
            blocks.append(np.array([[0.0, wn], [0.0, 0.0]]))
            left -= 2
        elif k == "fast_real":
            blocks.append(np.array([[-wn * lu(rng, 0.5, 2)]]))
            left -= 1
        elif k == "slow_real":
            blocks.append(np.array([[-wn * lu(rng, -4, -1)]]))
            left -= 1
        elif k == "unstable_real":
            blocks.append(np.array([[wn * lu(rng, -1.5, 0)]]))
            left -= 1
        else:
            blocks.append(np.array([[0.0]]))
            left -= 1
        kinds.append(k)
    J = sla.block_diag(*blocks)
    r = rng.random()
    if r < 0.2:
        T, tkind = np.eye(n), "identity"
    elif r < 0.45:
        T, tkind = np.linalg.qr(rng.standard_normal((n, n)))[0], "orthogonal"
    elif r < 0.65:
        T, tkind = rng.standard_normal((n, n)), "random"
    elif r < 0.85:
        U = np.linalg.qr(rng.standard_normal((n, n)))[0]
        V = np.linalg.qr(rng.standard_normal((n, n)))[0]
        k = rng.uniform(1, 3)
        T, tkind = U @ np.diag(10 ** rng.uniform(-k, k, n)) @ V, "bad"
    else:  # unit mismatch: a diagonal scaling over decades
        T, tkind = np.diag(10 ** rng.uniform(-3, 3, n)), "diag_scale"
    A = T @ J @ np.linalg.inv(T)
    return A, kinds, tkind


def stabilizable(A, B):
    ev = np.linalg.eigvals(A)
    n = A.shape[0]
    for lam in ev:
        if lam.real >= -1e-12 * max(1.0, abs(lam)):
            M = np.hstack([A - lam * np.eye(n), B])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] < 1e-9 * s[0]:
                return False
    return True


def detectable(A, C):
    return stabilizable(A.T, C.T)



def cl_radius(A, B, Q, R):
    P = sla.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    ev = np.linalg.eigvals(A - B @ K)
    if not np.all(np.isfinite(ev)) or ev.real.max() >= 0:
        raise ValueError("not stabilizing")
    return np.abs(ev).max(), K


def scaled_weights(A, B, qshape, R, target):
    """rho with Q = rho diag(qshape) whose LQR closed loop has spectral radius ~ target."""
    base = float(np.mean(np.diag(R))) * (max(np.linalg.norm(A, 2), 1e-3) / np.linalg.norm(B, 2)) ** 2
    base = base / float(np.mean(qshape))
    lo, hi = math.log10(base) - 4.0, math.log10(base) + 6.0
    best = None
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        try:
            rad, K = cl_radius(A, B, np.diag(qshape * 10 ** mid), R)
        except Exception:
            hi = mid
            continue
        best = (mid, rad, K)
        if rad > target:
            hi = mid
        else:
            lo = mid
        if hi - lo < 0.05:
            break
    if best is None:
        return qshape * base, None, None
    return qshape * 10 ** best[0], best[2], best[1]


def gen(seed):
    rng = np.random.default_rng(seed)
    info = {"seed": seed}
    n = int(rng.integers(2, 9))
    nu = int(rng.integers(1, 4)) if rng.random() < 0.6 else 1
    nu = min(nu, n)
    nw = int(rng.integers(1, 4)) if rng.random() < 0.6 else 1
    w0 = lu(rng, -1, 4)
    for _ in range(50):
        A, kinds, tkind = build_A(rng, n, w0)
        bscale = lu(rng, -7, 7) if rng.random() < 0.7 else 1.0
        B_u = rng.standard_normal((n, nu)) * bscale
        if rng.random() < 0.3:  # column scales differ too
            B_u = B_u * (10 ** rng.uniform(-2, 2, nu))
        if stabilizable(A, B_u) and np.all(np.isfinite(A)):
            break
    info.update(n=n, nu=nu, nw=nw, w0=w0, kinds=kinds, T=tkind)
    B_w = rng.standard_normal((n, nw)) * (lu(rng, -7, 7) if rng.random() < 0.7 else 1.0)
    if rng.random() < 0.3:  # disturbance enters with u (matched)
        B_w = B_u[:, [int(rng.integers(0, nu))] * nw] * (10 ** rng.uniform(-3, 3, nw))

    # performance outputs
    zrows_C, zrows_Du, zrows_Dw, znames, zkind = [], [], [], [], []
    n_err = int(rng.integers(1, 4))
    escale = lu(rng, -7, 7) if rng.random() < 0.6 else 1.0
    for i in range(n_err):
        if rng.random() < 0.5:
            c = np.zeros(n)
            c[int(rng.integers(0, n))] = 1.0
        else:
            c = rng.standard_normal(n)
        zrows_C.append(c * escale * lu(rng, -1, 1))
        zrows_Du.append(np.zeros(nu))
        zrows_Dw.append(np.zeros(nw))
        znames.append("e%d" % i)
        zkind.append("err")
    n_eff = int(rng.integers(0, nu + 1))
    for i in range(n_eff):
        d = np.zeros(nu)
        d[i] = lu(rng, -4, 4) if rng.random() < 0.4 else 1.0
        zrows_C.append(np.zeros(n))
        zrows_Du.append(d)
        zrows_Dw.append(np.zeros(nw))
        znames.append("u%d_z" % i)
        zkind.append("eff")
    if rng.random() < 0.15:  # an output with direct feedthrough from w
        zrows_C.append(rng.standard_normal(n) * escale)
        zrows_Du.append(np.zeros(nu))
        zrows_Dw.append(rng.standard_normal(nw) * escale * lu(rng, -2, 0))
        znames.append("ew")
        zkind.append("feed")
    C_z = np.array(zrows_C)
    D_zu = np.array(zrows_Du)
    D_zw = np.array(zrows_Dw)

    # measurements
    full = rng.random() < 0.65
    D_yw = None
    D_yu = None
    if full:
        r = rng.random()
        if r < 0.6:
            C_y = np.eye(n)
        elif r < 0.8:
            C_y = np.diag(10 ** rng.uniform(-4, 4, n))
        else:
            C_y = rng.standard_normal((n, n))
        ny = n
    else:
        ny = int(rng.integers(1, n)) if n > 1 else 1
        C_y = rng.standard_normal((ny, n)) * (lu(rng, -4, 4) if rng.random() < 0.5 else 1.0)
        # must be detectable for LQG
        for _ in range(20):
            if detectable(A, C_y):
                break
            C_y = rng.standard_normal((ny, n))
        if rng.random() < 0.2:
            D_yw = rng.standard_normal((ny, nw)) * lu(rng, -3, 0) * np.abs(C_y).max()
        if rng.random() < 0.1:
            D_yu = rng.standard_normal((ny, nu)) * lu(rng, -6, -2)
    info.update(full=full, ny=ny)
    detect_y = detectable(A, C_y)

    domain = "sampled" if rng.random() < 0.45 else "continuous"
    fastest = max(np.abs(np.linalg.eigvals(A)).max(), 1e-3)
    servo = fastest / (2 * math.pi) * lu(rng, -0.3, 3)
    servo = min(max(servo, 1e-3), 1e9)
    info.update(domain=domain, servo=servo)

    wn_ = ["w%d" % i for i in range(nw)]
    un_ = ["u%d" % i for i in range(nu)]
    yn_ = ["y%d" % i for i in range(ny)]

    # controllers
    ctrl = []
    nc = int(rng.integers(2, 7))
    lqr_ok = full and D_yu is None
    Cy_inv = np.linalg.inv(C_y) if lqr_ok else None
    wild = rng.random() < 0.12  # weights drawn without regard to the plant's scale
    info["wild"] = wild
    ev = np.abs(np.linalg.eigvals(A))
    ev = ev[ev > 0]
    wref = float(np.exp(np.mean(np.log(ev)))) if ev.size else 1.0
    wref = max(wref, 2.0 * max(0.0, np.linalg.eigvals(A).real.max()))
    cl_rad = []
    stab_w = stabilizable(A, B_w)

    def weights(nq, m):
        """(q, r, K) with a closed-loop bandwidth near a drawn target (or wild ones)."""
        shape = 10 ** rng.uniform(-3, 3, nq)
        rr = 10 ** rng.uniform(-1, 1, m)
        if wild:
            return shape * lu(rng, -6, 6), rr * lu(rng, -6, 6), None
        target = wref * lu(rng, -0.7, 1.3)
        q, K, rad = scaled_weights(A, B_u, shape, np.diag(rr), target)
        if rad is not None:
            cl_rad.append(rad)
        # the overall scale of (Q, R) does not change K: spread it over decades
        sc = lu(rng, -4, 4)
        return q * sc, rr * sc, K

    def filter_v(mv, target):
        shape = 10 ** rng.uniform(-2, 2, mv)
        if wild or not stab_w:
            return shape * lu(rng, -8, 2)
        W = np.eye(nw)
        base = (np.linalg.norm(C_y, 2) / max(np.linalg.norm(A, 2), 1e-300)) ** 2 * 0 + 1.0
        base = math.log10(max(np.linalg.norm(B_w, 2) ** 2 * np.linalg.norm(C_y, 2) ** 2 / max(np.linalg.norm(A, 2), 1e-300) ** 2, 1e-300))
        lo, hi, best = base - 6.0, base + 6.0, None
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            try:
                rad, _K = cl_radius(A.T, C_y.T, B_w @ W @ B_w.T + 1e-300 * np.eye(n), np.diag(shape * 10 ** mid))
            except Exception:
                lo = mid
                continue
            best = mid
            if rad > target:
                lo = mid  # too fast: more measurement noise
            else:
                hi = mid
            if hi - lo < 0.05:
                break
        return shape * 10 ** (best if best is not None else 0.0)

    for j in range(nc):
        r = rng.random()
        name = "k%d" % j
        if lqr_ok and r < 0.45:
            q, rr, _ = weights(n, nu)
            if rng.random() < 0.1:  # a zero weight where detectability survives
                q2 = q.copy()
                q2[int(rng.integers(0, n))] = 0.0
                if detectable(A, np.diag(np.sqrt(q2))):
                    q = q2
            if rng.random() < 0.15:
                G = rng.standard_normal((n, n))
                qtxt = mat(G @ G.T * float(np.mean(q)))
            else:
                qtxt = vec(q)
            ctrl.append('name = "%s"\nlqr = { q = %s, r = %s }' % (name, qtxt, vec(rr)))
        elif lqr_ok and r < 0.65:
            # explicit gain: a perturbed continuous LQR gain, u = K y
            q, rr, Kl = weights(n, nu)
            if Kl is None:
                try:
                    P = sla.solve_continuous_are(A, B_u, np.diag(q), np.diag(rr))
                    Kl = np.diag(1 / rr) @ B_u.T @ P
                except Exception:
                    Kl = rng.standard_normal((nu, n)) * lu(rng, -3, 3)
            K = -Kl @ Cy_inv * rng.uniform(0.6, 1.6)
            ctrl.append('name = "%s"\ngain = %s' % (name, mat(K)))
        elif r < 0.85 and detect_y and D_yu is None and stab_w:
            q, rr, _ = weights(n, nu)
            v = filter_v(ny, wref * lu(rng, -0.5, 1.5))
            s = 'name = "%s"\nlqg = { q = %s, r = %s, v = %s' % (name, vec(q), vec(rr), vec(v))
            ctrl.append(s + " }")
        elif r < 0.93:
            # a dynamic controller: a gain through a first-order low-pass per input
            if lqr_ok:
                q, rr, Kl = weights(n, nu)
                K0 = -Kl @ Cy_inv if Kl is not None else -rng.standard_normal((nu, ny))
            else:
                K0 = -rng.standard_normal((nu, ny)) * lu(rng, -3, 1)
            a = wref * lu(rng, 0, 2)
            Ak = -a * np.eye(nu)
            Bk = a * K0
            Ck = np.eye(nu)
            s = 'name = "%s"\nstate_space = { A = %s, B = %s, C = %s' % (name, mat(Ak), mat(Bk), mat(Ck))
            if rng.random() < 0.3:
                s += ", D = %s" % mat(0.1 * K0)
            ctrl.append(s + " }")
        else:
            K = -rng.standard_normal((nu, ny)) * lu(rng, -4, 4)
            ctrl.append('name = "%s"\ngain = %s' % (name, mat(K)))
    # the servo rate: from the closed loops' bandwidth, fast or barely fast enough
    wcl = max(cl_rad) if cl_rad else fastest
    servo = wcl / (2 * math.pi) * lu(rng, -0.3, 2.5)
    servo = min(max(servo, 1e-3), 1e9)
    info.update(servo=servo)
    # controllers with direct feedthrough (H2 needs D_zu K D_yw = 0)
    any_D = any(("gain =" in c) or ("lqr =" in c) or (", D =" in c) for c in ctrl)

    # specs
    specs = []
    ns = int(rng.integers(1, 6))
    measures = ["hinf", "h2", "step_peak", "peak_to_peak", "robust"]
    err_idx = [i for i, k in enumerate(zkind) if k == "err"]
    eff_idx = [i for i, k in enumerate(zkind) if k == "eff"]
    for s_i in range(ns):
        m = measures[int(rng.choice(5, p=[0.3, 0.25, 0.2, 0.15, 0.1]))]
        ins = sorted(rng.choice(nw, size=int(rng.integers(1, nw + 1)), replace=False).tolist())
        outs = sorted(rng.choice(len(znames), size=int(rng.integers(1, min(3, len(znames)) + 1)),
                                 replace=False).tolist())
        if m == "h2" and domain == "continuous":
            bad = any(zkind[o] == "feed" for o in outs)
            if D_yw is not None and any_D and any(zkind[o] == "eff" for o in outs):
                bad = True
            if bad:
                outs = [o for o in outs if zkind[o] == "err"] or err_idx[:1]
        if m == "robust":
            if not eff_idx:
                m = "hinf"
            else:
                eo = sorted(rng.choice(eff_idx, size=int(rng.integers(1, len(eff_idx) + 1)),
                                       replace=False).tolist())
                ro = sorted(rng.choice(err_idx, size=int(rng.integers(1, len(err_idx) + 1)),
                                       replace=False).tolist())
        s = 'name = "s%d_%s"\nmeasure = "%s"\ninputs = %s\n' % (s_i, m, m, names([wn_[i] for i in ins]))
        if m == "robust":
            s += "effort_outputs = %s\nerror_outputs = %s\n" % (
                names([znames[i] for i in eo]), names([znames[i] for i in ro]))
            s += "delta_D = %s\ndelta_x = %s\n" % (f(lu(rng, -3, 0)), f(lu(rng, -3, 3)))
        else:
            s += "outputs = %s\n" % names([znames[i] for i in outs])
        if m == "step_peak" and rng.random() < 0.3:
            s += "input_scale = %s\n" % vec(10 ** rng.uniform(-3, 3, len(ins)))
        s += "max = @MAX%d@\n" % s_i
        specs.append(s)

    out = []
    out.append("# stress case seed %d: %s\n" % (seed, json.dumps(info)))
    out.append('[design]\nname = "stress_%d"\nservo_rate_hz = %s\ndomain = "%s"\n' % (seed, f(servo), domain))
    out.append('\n[plant]\nkind = "state_space"\n')
    out.append("A = %s\nB_w = %s\nB_u = %s\nC_z = %s\n" % (mat(A), mat(B_w), mat(B_u), mat(C_z)))
    if np.any(D_zu):
        out.append("D_zu = %s\n" % mat(D_zu))
    if np.any(D_zw):
        out.append("D_zw = %s\n" % mat(D_zw))
    out.append("C_y = %s\n" % mat(C_y))
    if D_yw is not None:
        out.append("D_yw = %s\n" % mat(D_yw))
    if D_yu is not None:
        out.append("D_yu = %s\n" % mat(D_yu))
    out.append("w = %s\nu = %s\nz = %s\ny = %s\n" % (names(wn_), names(un_), names(znames), names(yn_)))
    for c in ctrl:
        out.append("\n[[controllers]]\n" + c + "\n")
    for s in specs:
        out.append("\n[[specs]]\n" + s)
    if rng.random() < 0.6:
        out.append('\n[lp]\nobjective = "%s"\ntie_break = "%s"\nexact_lambda = %s\n' % (
            rng.choice(["max_margin", "feasibility"]), rng.choice(["leximin", "none"]),
            "true" if rng.random() < 0.5 else "false"))
    if rng.random() < 0.25:
        out.append("\n[samples]\ngenerate = true\nbudget = %d\nevaluations = %d\n" % (
            int(rng.integers(1, 3)), int(rng.integers(20, 41))))
        if rng.random() < 0.3:
            out.append("target_margin = %s\n" % f(rng.uniform(0, 0.5)))
    if rng.random() < 0.25:
        form = "static"
        if ny == 2 * nu and rng.random() < 0.5:
            form = "diagonal_pd"
        out.append('\n[structured]\nform = "%s"\nevaluations = %d\n' % (form, int(rng.integers(50, 121))))
    out.append("\n[outputs]\nfigures = %s\n" % ("true" if rng.random() < 0.2 else "false"))
    return "".join(out), ns, rng


# ---------------------------------------------------------------------------------------------
def run(spec_path, outdir, timeout=60):
    t0 = time.time()
    try:
        p = subprocess.run([EXE, spec_path, "-o", outdir, "--quiet", "--no-verify"],
                           capture_output=True, text=True, timeout=timeout)
        rc = p.returncode
        err = p.stderr
        out = p.stdout
    except subprocess.TimeoutExpired as e:
        rc = "timeout"
        err = (e.stderr or b"").decode() if isinstance(e.stderr, bytes) else (e.stderr or "")
        out = ""
    return rc, time.time() - t0, out, err


def met(upper, attained, mx):
    if upper is None:
        return False
    return upper <= mx * (1 + SPEC_TOL) and not (attained is not None and attained > mx * (1 + WIT_TOL))


def check(spec_path, outdir, rc):
    """Consistency problems of design.json (list of strings)."""
    probs = []
    path = os.path.join(outdir, "design.json")
    if rc not in (0, 1):
        if os.path.exists(path) and rc in (2, 3):
            probs.append("exit %s but design.json written" % rc)
        return probs
    if not os.path.exists(path):
        return ["exit %s but no design.json" % rc]
    d = json.load(open(path))
    specs = d["specs"]
    mx = {s["name"]: s["max"] for s in specs}
    sampled = d["domain"] == "sampled"
    if (rc == 0) != bool(d["meets_all"]):
        probs.append("exit %s but meets_all=%s" % (rc, d["meets_all"]))
    for s in d["samples"]:
        vals = s.get("values") or {}
        for k, m in mx.items():
            v = vals.get(k)
            if s.get("meets") and k in s["meets"] and s["meets"][k] and (v is None or v > m * (1 + SPEC_TOL)):
                probs.append("sample %s meets %s but value %r > max %r" % (s["name"], k, v, m))
            if s.get("meets") and s.get("usable") and k in s["meets"] and not s["meets"][k] and v is not None and v < m * (1 - 1e-6):
                probs.append("sample %s not meets %s but value %r < max %r" % (s["name"], k, v, m))
    c = d.get("combined")
    if c:
        col = "sampled" if sampled else "exact"
        low = "sampled_lower" if sampled else "exact_lower"
        mcol = "sampled_meets" if sampled else "meets"
        allm = "sampled_meets_all" if sampled else "meets_all"
        for k, m in mx.items():
            v = c[col].get(k)
            lo = c[low].get(k)
            mt = c[mcol].get(k)
            if mt != met(v, lo, m):
                probs.append("combined %s %s: meets=%s but value %r lower %r max %r" % (col, k, mt, v, lo, m))
            b = c["bound"].get(k)
            if v is not None and b is not None and v > b * (1 + 1e-6) + 1e-300:
                probs.append("combined %s %s: exact %r > LP bound %r (rel %.3g)" % (col, k, v, b, v / b - 1))
            if v is not None and lo is not None and lo > v * (1 + 1e-9):
                probs.append("combined %s %s: lower %r > upper %r" % (col, k, lo, v))
        if c[allm] != all(c[mcol].get(k) for k in mx):
            probs.append("combined %s inconsistent with per-spec" % allm)
        if d["meets_all"] and not c[allm]:
            probs.append("meets_all true but combined.%s false" % allm)
    elif d["meets_all"]:
        probs.append("meets_all without combined")
    st = d.get("structured")
    if st and st.get("K") is not None:
        col = st["sampled"] if sampled else st["continuous"]
        for k, m in mx.items():
            v = col.get(k)
            mt = (st["sampled_meets"] if sampled else st["meets"]).get(k)
            if mt and (v is None or v > m * (1 + SPEC_TOL)):
                probs.append("structured meets %s but %r > %r" % (k, v, m))
        wn = st.get("worst_normalized")
        if wn is not None and st.get("meets_all") and wn > 1 + 1e-6:
            probs.append("structured meets_all but worst_normalized %r" % wn)
    for a in d.get("answers", []):
        if a["meets_all"] and a["worst_normalized"] is not None and a["worst_normalized"] > 1 + 1e-6:
            probs.append("answer %s meets_all but worst %r" % (a["answer"], a["worst_normalized"]))
    lp = d.get("lp") or {}
    if lp.get("worst_normalized") is not None and lp.get("certificate_bound") is not None:
        if lp["certificate_bound"] > lp["worst_normalized"] * (1 + 1e-6) + 1e-12:
            probs.append("LP certificate %r > worst %r" % (lp["certificate_bound"], lp["worst_normalized"]))
    for x in ("lambda",):
        lam = (c or {}).get(x)
        if lam:
            vals = [v for v in lam.values() if v is not None]
            if vals and (abs(sum(vals) - 1) > 1e-6 or min(vals) < -1e-9):
                probs.append("lambda not convex: %r" % lam)
    return probs


def calibrate(spec_text, ns, rng, outdir, case_dir):
    """Thresholds: a run with every max = 1 gives each spec's sample values."""
    t1 = spec_text
    for k in range(ns):
        t1 = t1.replace("@MAX%d@" % k, "1.0")
    p1 = os.path.join(case_dir, "calib.toml")
    open(p1, "w").write(t1)
    rc, dt, out, err = run(p1, outdir)
    typ = [None] * ns
    if rc in (0, 1) and os.path.exists(os.path.join(outdir, "design.json")):
        d = json.load(open(os.path.join(outdir, "design.json")))
        names_ = [s["name"] for s in d["specs"]]
        for k, nm in enumerate(names_):
            vs = [s["values"].get(nm) for s in d["samples"] if s.get("usable")]
            vs = [v for v in vs if v is not None and v > 0 and math.isfinite(v)]
            if vs:
                typ[k] = float(np.exp(np.mean(np.log(vs))))
    text = spec_text
    for k in range(ns):
        t = typ[k] if typ[k] else lu(rng, -6, 6)
        r = rng.random()
        if r < 0.15:
            fac = lu(rng, 2.5, 3.5)
        elif r < 0.3:
            fac = lu(rng, -3.5, -2.5)
        elif r < 0.7:
            fac = rng.uniform(0.6, 1.4)
        else:
            fac = lu(rng, -1, 1)
        text = text.replace("@MAX%d@" % k, f(t * fac))
    return text, (p1, rc, dt, out, err)


def record(res, f_):
    f_.write(json.dumps(res) + "\n")
    f_.flush()


def main():
    if sys.argv[1] == "gen":
        seed = int(sys.argv[2])
        text, ns, rng = gen(seed)
        for k in range(ns):
            text = text.replace("@MAX%d@" % k, "1.0")
        if len(sys.argv) > 3:
            open(sys.argv[3], "w").write(text)
        else:
            print(text)
        return
    if sys.argv[1] == "check":
        print(check(sys.argv[2], sys.argv[3], int(sys.argv[4])))
        return
    first, count = int(sys.argv[2]), int(sys.argv[3])
    os.makedirs(HERE, exist_ok=True)
    resf = open(os.path.join(HERE, "results.jsonl"), "a")
    for seed in range(first, first + count):
        case_dir = os.path.join(HERE, "cases", "%05d" % seed)
        os.makedirs(case_dir, exist_ok=True)
        text, ns, rng = gen(seed)
        outdir = os.path.join(case_dir, "out_calib")
        final, (p1, rc1, dt1, o1, e1) = calibrate(text, ns, rng, outdir, case_dir)
        probs1 = check(p1, outdir, rc1)
        record({"seed": seed, "phase": "calib", "rc": rc1, "time": round(dt1, 3),
                "stderr": e1.strip().splitlines()[-3:], "problems": probs1}, resf)
        p2 = os.path.join(case_dir, "final.toml")
        open(p2, "w").write(final)
        outdir2 = os.path.join(case_dir, "out_final")
        rc2, dt2, o2, e2 = run(p2, outdir2)
        probs2 = check(p2, outdir2, rc2)
        record({"seed": seed, "phase": "final", "rc": rc2, "time": round(dt2, 3),
                "stderr": e2.strip().splitlines()[-3:], "problems": probs2}, resf)
        flag = lambda rc, pr: (rc not in (0, 1)) or pr
        print("%5d calib rc=%s %.2fs | final rc=%s %.2fs %s%s" % (
            seed, rc1, dt1, rc2, dt2, "FLAG " if flag(rc1, probs1) or flag(rc2, probs2) else "",
            (e1.strip().splitlines() or [""])[-1][:150] if flag(rc1, probs1) else
            (e2.strip().splitlines() or [""])[-1][:150] if flag(rc2, probs2) else ""), flush=True)


if __name__ == "__main__":
    main()

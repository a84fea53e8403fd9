"""The exported gains against the report's numbers, by an independent computation.

synthesize writes K* to gains.json (the controller to load on the servo) and its spec values to
design.json. Here the plant is read from the spec file (a state_space plant), closed with the
exported K* by numpy, and every spec is evaluated again with numpy and scipy only: H-infinity by a
dense frequency sweep refined at its peaks, H2 by scipy's Lyapunov solvers, the step peak by a fine
simulation (for the sampled loop: the continuous plant inside every period), peak-to-peak by the
impulse response integrated exactly between its sign changes (the pulse response's sum for the
sampled loop); a measure without an independent check here fails the test. Each certified interval [attained, upper] in design.json must contain what the
independent computation finds, up to that computation's own resolution, and the upper bound must be
tight. Both domains are checked: the shipped two_mass_servo spec (designed in the sampled domain:
the discrete K* as designed) and the same spec designed in the continuous domain (the continuous
K* and its zero-order hold as exported). Run by CTest with Debian's python3 (CCS_SYNTHESIZE_EXE,
CCS_SOURCE_DIR set there): python3 -m unittest test_exported_gains."""

import json
import os
import pathlib
import subprocess
import tempfile
import tomllib
import unittest

import numpy as np
from scipy import linalg, optimize

ROOT = pathlib.Path(os.environ.get("CCS_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
SYNTHESIZE = os.environ.get("CCS_SYNTHESIZE_EXE", str(ROOT / "build" / "apps" / "synthesize"))


def plant_from_spec(spec):
    """The generalized plant of a state_space spec from its matrices, or the paper's error plant
    of a frenet_error spec built here from its definition (plant_models/generalized_plant.h,
    Eq. 40): x = [eps; eps_dot] per axis (t, n, b), eps_ddot = -u + d, z = [eps; eps_dot; u;
    m_eff u], y = [eps; eps_dot] (no noise channels)."""
    p = spec["plant"]
    if p["kind"] == "frenet_error":
        assert not p.get("noise_eps") and not p.get("noise_eps_dot")
        I, O = np.eye(3), np.zeros((3, 3))
        m_eff = float(p.get("m_eff", 1.0))
        ax = ["t", "n", "b"]
        return dict(A=np.block([[O, I], [O, O]]), Bw=np.vstack([O, I]), Bu=np.vstack([O, -I]),
                    Cz=np.block([[I, O], [O, I], [O, O], [O, O]]), Dzw=np.zeros((12, 3)),
                    Dzu=np.vstack([O, O, I, m_eff * I]), Cy=np.eye(6), Dyw=np.zeros((6, 3)),
                    Dyu=np.zeros((6, 3)), w=[f"d_{a}" for a in ax],
                    z=[f"eps_{a}" for a in ax] + [f"eps_dot_{a}" for a in ax] +
                    [f"u_{a}" for a in ax] + [f"f_{a}" for a in ax])
    A = np.array(p["A"], float)
    Bw, Bu, Cz = np.array(p["B_w"], float), np.array(p["B_u"], float), np.array(p["C_z"], float)
    Cy = np.array(p["C_y"], float)
    nw, nu, nz, ny = Bw.shape[1], Bu.shape[1], Cz.shape[0], Cy.shape[0]
    get = lambda k, r, c: np.array(p[k], float) if k in p else np.zeros((r, c))
    return dict(A=A, Bw=Bw, Bu=Bu, Cz=Cz, Dzw=get("D_zw", nz, nw), Dzu=get("D_zu", nz, nu), Cy=Cy,
                Dyw=get("D_yw", ny, nw), Dyu=get("D_yu", ny, nu), w=p["w"], z=p["z"])


def close(P, Ap, Bwp, Bup, K):
    """w -> z of the plant (Ap, Bwp, Bup with P's output maps) closed by u = K y (positive
    feedback, gains.json's convention), on the states [x; x_K]. Needs D_yu = 0."""
    assert not P["Dyu"].any()
    Ak, Bk, Ck, Dk = K
    n, nk = Ap.shape[0], Ak.shape[0]
    # u = Ck xk + Dk (Cy x + Dyw w)
    Ux = Dk @ P["Cy"]
    Uk = Ck
    Uw = Dk @ P["Dyw"]
    A = np.block([[Ap + Bup @ Ux, Bup @ Uk], [Bk @ P["Cy"], Ak]]) if nk else Ap + Bup @ Ux
    B = np.vstack([Bwp + Bup @ Uw, Bk @ P["Dyw"]]) if nk else Bwp + Bup @ Uw
    C = np.hstack([P["Cz"] + P["Dzu"] @ Ux, P["Dzu"] @ Uk]) if nk else P["Cz"] + P["Dzu"] @ Ux
    D = P["Dzw"] + P["Dzu"] @ Uw
    return A, B, C, D


def hold(P, T):
    """The plant with w and u held over T: one exponential of the augmented matrix."""
    A, Bw, Bu = P["A"], P["Bw"], P["Bu"]
    n, nw, nu = A.shape[0], Bw.shape[1], Bu.shape[1]
    M = np.zeros((n + nw + nu, n + nw + nu))
    M[:n, :n], M[:n, n:n + nw], M[:n, n + nw:] = A, Bw, Bu
    E = linalg.expm(M * T)
    return E[:n, :n], E[:n, n:n + nw], E[:n, n + nw:]


def sigma_max(A, B, C, D, s):
    G = C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D
    return np.linalg.svd(G, compute_uv=False)[0]


def dense_peak(f, grid):
    """max of f over the grid, each of the five best local maxima refined by a bounded scalar
    search between its neighbours."""
    vals = np.array([f(x) for x in grid])
    best = float(vals.max())
    idx = [i for i in range(len(grid))
           if vals[i] >= vals[max(i - 1, 0)] and vals[i] >= vals[min(i + 1, len(grid) - 1)]]
    idx = sorted(idx, key=lambda i: -vals[i])[:5]
    for i in idx:
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        r = optimize.minimize_scalar(lambda x: -f(x), bounds=(lo, hi), method="bounded",
                                     options={"xatol": 1e-14 * max(abs(hi), 1e-300)})
        best = max(best, -r.fun)
    return best


def hinf_continuous(A, B, C, D):
    lam = np.abs(np.linalg.eigvals(A))
    grid = np.concatenate([[0.0], np.logspace(np.log10(lam.min()) - 3, np.log10(lam.max()) + 3,
                                              20000)])
    return dense_peak(lambda w: sigma_max(A, B, C, D, 1j * w), grid)


def hinf_discrete(A, B, C, D):
    grid = np.concatenate([[0.0], np.logspace(-7, np.log10(np.pi), 20000)])
    return dense_peak(lambda th: sigma_max(A, B, C, D, np.exp(1j * th)), grid)


def refined_trace(solve, residual, C, W):
    """trace(C W C') after one refinement of scipy's Gramian W by the solution for its residual,
    formed in long double: a plain double solve was 6.5e-12 off on the 12-state contour mix
    (gains 1e14 against errors of 1e-7), the refined one agrees with a second refinement to the
    last bit."""
    L = np.longdouble
    W = W + solve(residual(W.astype(L)).astype(float))
    return float(np.trace(C.astype(L) @ W.astype(L) @ C.T.astype(L)))


def h2_continuous(A, B, C):
    L = np.longdouble
    Al, BB = A.astype(L), B.astype(L) @ B.T.astype(L)
    W = linalg.solve_continuous_lyapunov(A, -B @ B.T)
    tr = refined_trace(lambda R: linalg.solve_continuous_lyapunov(A, -R),
                       lambda Wl: Al @ Wl + Wl @ Al.T + BB, C, W)
    return float(np.sqrt(tr))


def h2_sampled(A, B, C, D, T):
    L = np.longdouble
    Al, BB = A.astype(L), B.astype(L) @ B.T.astype(L)
    W = linalg.solve_discrete_lyapunov(A, B @ B.T)
    tr = refined_trace(lambda R: linalg.solve_discrete_lyapunov(A, R),
                       lambda Wl: Al @ Wl @ Al.T - Wl + BB, C, W)
    return float(np.sqrt((tr + np.sum(D * D)) / T))


def l1_sampled(A, B, C, D):
    """max_i sum_j (|D_ij| + sum_k |C_i A^(k-1) B_j|) in long double (in double the sum of some
    10^4 terms of a lightly damped loop's pulse response was 5e-10 low), over the periods in
    which rho^k falls to 1e-20 (a small term alone ends nothing: an oscillating response
    crosses zero)."""
    L = np.longdouble
    rho = max(abs(np.linalg.eigvals(A)))
    periods = int(np.ceil(np.log(1e-20) / np.log(rho)))
    A, B, C = A.astype(L), B.astype(L), C.astype(L)
    total = np.abs(D).sum(axis=1).astype(L)
    X = B.copy()
    for _ in range(periods):
        total += np.abs(C @ X).sum(axis=1)
        X = A @ X
    assert np.abs(C @ X).max() <= 1e-16 * total.max()
    return float(total.max())


def l1_continuous(A, B, C, D):
    """max_i sum_j int_0^inf |C_i e^{At} B_j| dt (D = 0): the impulse response's sign changes
    found on a grid of 0.02 / max |pole| up to 40 / decay and refined by brentq, and h integrated
    exactly between them (int_a^b C e^{At} B dt = C A^-1 (e^{Ab} - e^{Aa}) B)."""
    assert not np.any(D), "l1 of a map with feedthrough is infinite"
    lam = np.linalg.eigvals(A)
    h = 0.02 / np.abs(lam).max()
    horizon = 40.0 / -np.real(lam).max()
    Phi = linalg.expm(A * h)
    Ainv = np.linalg.inv(A)
    totals = np.zeros(C.shape[0])
    for j in range(B.shape[1]):
        for i in range(C.shape[0]):
            c, b = C[i], B[:, j]
            imp = lambda t: float(c @ linalg.expm(A * t) @ b)
            cut = [0.0]
            x, t, prev = b.copy(), 0.0, float(c @ b)
            while t < horizon:
                x = Phi @ x
                t += h
                v = float(c @ x)
                if (v > 0) != (prev > 0) and v != 0.0:
                    cut.append(optimize.brentq(imp, t - h, t, xtol=1e-15 * t, rtol=1e-15))
                prev = v
            cut.append(np.inf)
            E = [linalg.expm(A * tt) if np.isfinite(tt) else np.zeros_like(A) for tt in cut]
            totals[i] += sum(abs(float(c @ Ainv @ (E[k + 1] - E[k]) @ b))
                             for k in range(len(cut) - 1))
    return float(totals.max())


def step_peak_continuous(A, B, C, D, u):
    """sup_t ||y(t)|| for the step u at t = 0 from rest: a fine march with the exact transition
    (steps of 0.05 / max |pole|) until the transient is 1e-12 of the peak, then the best step
    refined by a bounded search on the exact response."""
    lam = np.linalg.eigvals(A)
    h = 0.05 / np.abs(lam).max()
    Bu = B @ u
    z0 = np.linalg.solve(A, Bu)  # x(t) = e^{At} z0 - z0
    yinf = -C @ z0 + D @ u
    Phi = linalg.expm(A * h)
    z = z0.copy()
    best, best_t, t = float(np.linalg.norm(D @ u)), 0.0, 0.0
    decay = -np.real(lam).max()
    horizon = 40.0 / decay
    while t < horizon:
        z = Phi @ z
        t += h
        v = float(np.linalg.norm(yinf + C @ z))
        if v > best:
            best, best_t = v, t
    f = lambda tt: float(np.linalg.norm(yinf + C @ (linalg.expm(A * tt) @ z0)))
    r = optimize.minimize_scalar(lambda tt: -f(tt), bounds=(max(best_t - h, 0.0), best_t + h),
                                 method="bounded", options={"xatol": 1e-15})
    return max(best, -r.fun, float(np.linalg.norm(yinf)))


def step_peak_sampled(P, Kd, T, w_idx, z_idx, u):
    """sup_t ||z(t)|| of the sampled-data loop for the step w = u at t = 0 from rest: the
    discrete loop marched period by period until rho^k of the closed loop falls to 1e-18, and
    inside each period the continuous plant at 64 points (its exact transition from the held
    [x; w; u]); the best period refined by a bounded search on the exact inter-sample response."""
    A, Bw, Bu = P["A"], P["Bw"][:, w_idx], P["Bu"]
    Cz, Dzw, Dzu = P["Cz"][z_idx], P["Dzw"][np.ix_(z_idx, w_idx)], P["Dzu"][z_idx]
    Cy, Dyw = P["Cy"], P["Dyw"][:, w_idx]
    Ak, Bk, Ck, Dk = Kd
    n, nw, nu = A.shape[0], Bw.shape[1], Bu.shape[1]
    nq = n + nw + nu
    M = np.zeros((nq, nq))
    M[:n, :n], M[:n, n:n + nw], M[:n, n + nw:] = A, Bw, Bu
    Zq = np.hstack([Cz, Dzw, Dzu])
    N = 64
    E = [Zq @ linalg.expm(M * (T * i / N)) for i in range(N + 1)]
    Estack = np.vstack(E)
    Phi = linalg.expm(M * T)[:n]  # x[k+1] = Phi q[k]
    rho = max(abs(np.linalg.eigvals(close(P, *hold(P, T), Kd)[0])))
    periods = int(np.ceil(np.log(1e-18) / np.log(rho)))

    def held(x, xk):  # q[k] = [x; w; u[k]] and the controller's next state
        y = Cy @ x + Dyw @ u
        return np.concatenate([x, u, Ck @ xk + Dk @ y]), Ak @ xk + Bk @ y

    x, xk = np.zeros(n), np.zeros(Ak.shape[0])
    best, best_k = 0.0, 0
    for k in range(periods):
        q, xk_next = held(x, xk)
        v = float(np.linalg.norm((Estack @ q).reshape(N + 1, -1), axis=1).max())
        if v > best:
            best, best_k = v, k
        x, xk = Phi @ q, xk_next
    x, xk = np.zeros(n), np.zeros(Ak.shape[0])
    for _ in range(best_k):
        q, xk = held(x, xk)
        x = Phi @ q
    q, _ = held(x, xk)
    f = lambda tau: float(np.linalg.norm(Zq @ linalg.expm(M * tau) @ q))
    i = int(np.argmax([np.linalg.norm(e @ q) for e in E]))
    r = optimize.minimize_scalar(lambda tau: -f(tau), bounds=(T * max(i - 1, 0) / N,
                                                             T * min(i + 1, N) / N),
                                 method="bounded", options={"xatol": 1e-16})
    return max(best, -r.fun)


class ExportedGains:
    """Shared checks; the subclasses choose the domain."""

    spec_file, domain = None, None

    @classmethod
    def setUpClass(cls):
        text = (ROOT / "examples" / cls.spec_file).read_text()
        if cls.domain == "continuous" and 'domain = "sampled"' in text:
            text = text.replace('domain = "sampled"', 'domain = "continuous"')
        cls.tmp = tempfile.TemporaryDirectory()
        spec_path = pathlib.Path(cls.tmp.name) / "spec.toml"
        spec_path.write_text(text)
        out = pathlib.Path(cls.tmp.name) / "out"
        rc = subprocess.run([SYNTHESIZE, str(spec_path), "-o", str(out), "--quiet", "--no-verify"])
        assert rc.returncode in (0, 1), rc
        cls.spec = tomllib.loads(text)
        cls.design = json.loads((out / "design.json").read_text())
        cls.gains = json.loads((out / "gains.json").read_text())
        cls.P = plant_from_spec(cls.spec)
        cls.T = 1.0 / cls.spec["design"]["servo_rate_hz"]

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def kstar(self, which):
        g = self.gains[which]
        keys = ("A", "B", "C", "D") if which == "continuous" else ("Ad", "Bd", "Cd", "Dd")
        A, B, C, D = (np.array(g[k], float) for k in keys)
        nu, ny = D.shape
        n = A.shape[0] if A.size else 0  # a static K*: empty state matrices
        return A.reshape(n, n), B.reshape(n, ny), C.reshape(nu, n), D

    def continuous_loop(self):
        K = self.kstar("continuous")
        return close(self.P, self.P["A"], self.P["Bw"], self.P["Bu"], K)

    def sampled_loop(self):
        Ad, Bwd, Bud = hold(self.P, self.T)
        return close(self.P, Ad, Bwd, Bud, self.kstar("discrete"))

    def check_interval(self, name, independent, lower, upper, gap):
        """lower <= independent <= upper up to 1e-12 (the independent computation's resolution:
        refined dense sweeps, Lyapunov solves, long-double sums), and upper within `gap` of it
        (the certified bound is tight: the measure's documented gap)."""
        with self.subTest(spec=name):
            self.assertLessEqual(independent, upper * (1.0 + 1e-12), name)
            self.assertGreaterEqual(independent, lower * (1.0 - 1e-12), name)
            self.assertLessEqual(upper, independent * (1.0 + gap), name)

    def check_column(self, column, loop, sampled):
        A, B, C, D = loop
        if sampled:
            self.assertLess(max(abs(np.linalg.eigvals(A))), 1.0)
        else:
            self.assertLess(np.real(np.linalg.eigvals(A)).max(), 0.0)
        values = self.design["combined"][column]
        lowers = self.design["combined"][column + "_lower"]
        for s in self.spec["specs"]:
            name = s["name"]
            wi = [self.P["w"].index(n) for n in s["inputs"]]
            zi = [self.P["z"].index(n) for n in s.get("outputs", [])]
            Bs, Cs, Ds = B[:, wi], C[zi], D[np.ix_(zi, wi)]
            upper = values[name]
            lower = lowers[name]
            m = s["measure"]
            if m == "hinf":
                v = hinf_discrete(A, Bs, Cs, Ds) if sampled else hinf_continuous(A, Bs, Cs, Ds)
                self.check_interval(name, v, lower, upper, 2e-10)  # rel_tol 1e-10
            elif m == "h2":
                v = h2_sampled(A, Bs, Cs, Ds, self.T) if sampled else h2_continuous(A, Bs, Cs)
                self.check_interval(name, v, lower, upper, 1e-11)  # exact to 1e-11
            elif m == "step_peak":
                u = np.array(s.get("input_scale", [1.0] * len(wi)), float)
                if sampled:
                    v = step_peak_sampled(self.P, self.kstar("discrete"), self.T, wi, zi, u)
                else:
                    v = step_peak_continuous(A, Bs, Cs, Ds, u)
                # the march's rounding floor, not rel_tol, sets this gap (specs/measures.h: up
                # to ~2e-6 on random loops; 3.7e-8 on the contour mix's 12-state loop)
                self.check_interval(name, v, lower, upper, 1e-7)
            elif m == "robust":
                e_in = [self.P["z"].index(n) for n in s["effort_outputs"]]
                x_in = [self.P["z"].index(n) for n in s["error_outputs"]]
                hinf = hinf_discrete if sampled else hinf_continuous
                v = (s["delta_D"] * hinf(A, Bs, C[e_in], D[np.ix_(e_in, wi)]) +
                     s["delta_x"] * hinf(A, Bs, C[x_in], D[np.ix_(x_in, wi)]))
                self.check_interval(name, v, lower, upper, 2e-10)
            elif m == "peak_to_peak":
                v = l1_sampled(A, Bs, Cs, Ds) if sampled else l1_continuous(A, Bs, Cs, Ds)
                self.check_interval(name, v, lower, upper, 1e-8)
            else:
                self.fail(f"spec {name}: measure {m} has no independent check here")


class ContinuousDesign:
    """The checks of a design in the continuous domain: the continuous K*'s exact column, its
    zero-order hold's sampled column, and that the exported discrete K* is that hold (scipy's
    expm of the augmented matrix)."""

    def test_the_continuous_kstar_has_the_reported_exact_values(self):
        self.check_column("exact", self.continuous_loop(), False)

    def test_its_zero_order_hold_has_the_reported_sampled_values(self):
        self.check_column("sampled", self.sampled_loop(), True)

    def test_the_exported_discrete_kstar_is_the_zoh_of_the_continuous_one(self):
        self.assertEqual(self.gains["discrete"]["method"], "zoh")
        A, B, C, D = self.kstar("continuous")
        Ad, Bd, Cd, Dd = self.kstar("discrete")
        n, m = B.shape
        if n:
            M = np.zeros((n + m, n + m))
            M[:n, :n], M[:n, n:] = A, B
            E = linalg.expm(M * self.T)
            np.testing.assert_allclose(Ad, E[:n, :n], rtol=0, atol=1e-12 * np.abs(E[:n, :n]).max())
            np.testing.assert_allclose(Bd, E[:n, n:], rtol=0, atol=1e-12 * np.abs(E[:n, n:]).max())
        np.testing.assert_array_equal(Cd, C)
        np.testing.assert_array_equal(Dd, D)


class TwoMassServoSampled(ExportedGains, unittest.TestCase):
    """The shipped spec as it is: designed in the sampled domain, K* mixes two LQR samples."""
    spec_file, domain = "two_mass_servo.toml", "sampled"

    def test_the_designed_discrete_kstar_has_the_reported_sampled_values(self):
        self.assertEqual(self.gains["discrete"]["method"], "designed")
        self.assertAlmostEqual(self.gains["discrete"]["sample_time"], self.T, places=15)
        self.check_column("sampled", self.sampled_loop(), True)


class TwoMassServoContinuous(ContinuousDesign, ExportedGains, unittest.TestCase):
    """The same spec designed in the continuous domain: K* and its zero-order hold."""
    spec_file, domain = "two_mass_servo.toml", "continuous"


class ContourMix(ContinuousDesign, ExportedGains, unittest.TestCase):
    """The paper's error plant (gains of 1e7, errors of 1e-7 m) with a 6-state K* that mixes two
    LQR samples; H-infinity, step peak and H2 specs."""
    spec_file, domain = "lqr_contour_mix.toml", "continuous"

    def test_kstar_is_the_dynamic_mix(self):
        self.assertEqual(self.design["combined"]["controller"]["order"], 6)


class PaperCase(ContinuousDesign, ExportedGains, unittest.TestCase):
    """The paper's Table III case (K* = K1): the six specs, the robust measure among them."""
    spec_file, domain = "mmt_3pprs.toml", "continuous"


if __name__ == "__main__":
    unittest.main()

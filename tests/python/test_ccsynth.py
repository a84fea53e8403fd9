"""Tests of the Python module ccsynth (python/): each checks a property against a closed form,
an independent numpy computation, or the CLI's own outputs. Run by CTest with Debian's python3
(PYTHONPATH=build/python): python3 -m unittest test_ccsynth."""

import json
import os
import pathlib
import tempfile
import threading
import time
import tomllib
import unittest

import numpy as np

import ccsynth

ROOT = pathlib.Path(os.environ.get("CCS_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
PAPER = ROOT / "examples" / "mmt_3pprs.toml"


def short_verification_text():
    """The paper's case with a 0.3 s verification and no studies (fast)."""
    text = PAPER.read_text()
    text = text.replace("duration_s = 4.0", "duration_s = 0.3")
    text = text.replace(
        "spindle_sweep_rpm = [0.0, 50000.0, 100000.0, 150000.0, 200000.0, 250000.0]",
        "spindle_sweep_rpm = []\ncontour_vs_axial = false\ntable_v = false")
    return text


def second_order(zeta, wn=1.0):
    A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    B = np.array([[0.0], [wn * wn]])
    C = np.array([[1.0, 0.0]])
    return A, B, C, np.zeros((1, 1))


class Measures(unittest.TestCase):
    def test_h2_of_a_first_order_lag_is_one_over_sqrt_2a(self):
        for a in (1e-3, 1.0, 1e4):
            A, B, C, D = np.array([[-a]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1))
            self.assertAlmostEqual(ccsynth.h2(A, B, C, D) * np.sqrt(2 * a), 1.0, places=10)

    def test_hinf_of_a_lightly_damped_mode_is_its_resonance_peak_and_certified(self):
        for zeta in (0.3, 0.05, 1e-3):
            h = ccsynth.hinf(*second_order(zeta, 50.0))
            exact = 1.0 / (2.0 * zeta * np.sqrt(1.0 - zeta * zeta))
            self.assertTrue(h["certified"])
            self.assertLessEqual(h["lower"], exact * (1 + 1e-12))
            self.assertGreaterEqual(h["upper"], exact * (1 - 1e-12))
            self.assertLessEqual(h["gap"], 1e-9)

    def test_hinf_is_above_a_dense_numpy_evaluation_of_a_random_mimo_system(self):
        rng = np.random.default_rng(3)
        n, m, p = 6, 2, 3
        A = rng.standard_normal((n, n))
        A -= (np.max(np.linalg.eigvals(A).real) + 0.05) * np.eye(n)  # stable, lightly damped
        B, C, D = rng.standard_normal((n, m)), rng.standard_normal((p, n)), 0.1 * rng.standard_normal((p, m))
        h = ccsynth.hinf(A, B, C, D)
        w = np.logspace(-3, 3, 20001)
        dense = max(np.linalg.svd(C @ np.linalg.solve(1j * wk * np.eye(n) - A, B) + D,
                                  compute_uv=False)[0] for wk in w)
        self.assertGreaterEqual(h["upper"], dense * (1 - 1e-12))
        self.assertLessEqual(h["upper"], dense * (1 + 1e-3))  # the grid is within 0.1 %
        # A bound below the norm has no certificate.
        self.assertFalse(ccsynth.certify_hinf_bound(A, B, C, D, 0.999 * h["lower"])["holds"])

    def test_step_peak_is_the_closed_form_overshoot(self):
        zeta = 0.2
        s = ccsynth.step_peak(*second_order(zeta))
        overshoot = 1.0 + np.exp(-zeta * np.pi / np.sqrt(1 - zeta * zeta))
        self.assertAlmostEqual(s["peak"], overshoot, places=9)
        self.assertGreaterEqual(s["upper"], overshoot * (1 - 1e-12))
        self.assertAlmostEqual(s["time"], np.pi / np.sqrt(1 - zeta * zeta), places=6)

    def test_peak_to_peak_of_a_first_order_lag_is_its_dc_gain(self):
        p = ccsynth.peak_to_peak(np.array([[-4.0]]), np.array([[2.0]]), np.array([[1.0]]),
                                 np.zeros((1, 1)))
        self.assertAlmostEqual(p["norm"], 0.5, places=9)
        self.assertGreaterEqual(p["upper"], 0.5)

    def test_lqr_of_a_double_integrator_matches_the_closed_form_and_the_care_residual(self):
        A = np.array([[0.0, 1.0], [0.0, 0.0]])
        B = np.array([[0.0], [1.0]])
        qp, qv, r = 4e12, 9.6e7, 1.0  # Table II's K_p = 2e6, K_d = 1e4 (lqr/lqr.h)
        sol = ccsynth.lqr(A, B, np.diag([qp, qv]), np.array([[r]]))
        k_p = np.sqrt(qp / r)
        np.testing.assert_allclose(sol["K"], [[k_p, np.sqrt(qv / r + 2 * k_p)]], rtol=1e-12)
        P = sol["P"]
        res = A.T @ P + P @ A - P @ B @ B.T @ P / r + np.diag([qp, qv])
        self.assertLess(np.linalg.norm(res) / np.linalg.norm(np.diag([qp, qv])), 1e-10)
        self.assertTrue(np.all(sol["poles"].real < 0))

    def test_an_unstable_map_is_an_input_error_with_the_library_message(self):
        with self.assertRaises(ccsynth.InputError) as e:
            ccsynth.hinf(np.array([[1.0]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
        self.assertIn("not stable", str(e.exception))
        self.assertTrue(issubclass(ccsynth.InputError, ValueError))
        self.assertTrue(issubclass(ccsynth.NumericalError, RuntimeError))


class Synthesize(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.design = ccsynth.synthesize(PAPER, verify=False)

    def test_a_path_a_toml_string_and_a_dict_give_the_same_design(self):
        text = PAPER.read_text()
        from_text = ccsynth.synthesize(text, verify=False)
        from_dict = ccsynth.synthesize(tomllib.loads(text), verify=False)
        for d in (from_text, from_dict):
            np.testing.assert_array_equal(d.lambda_, self.design.lambda_)
            np.testing.assert_array_equal(d.exact, self.design.exact)
            np.testing.assert_array_equal(d.kstar["D"], self.design.kstar["D"])

    def test_the_result_holds_what_design_json_holds(self):
        d = self.design
        j = json.loads(d.design_json())
        self.assertEqual(j["meets_all"], d.meets_all)
        self.assertEqual(j["verdict"], d.verdict)
        self.assertEqual([s["name"] for s in j["specs"]], d.spec_names)
        self.assertAlmostEqual(float(np.sum(d.lambda_)), 1.0, places=12)
        self.assertEqual(len(d.samples), 5)
        self.assertEqual(d.samples[0]["name"], "K1")
        for k, name in enumerate(d.spec_names):
            self.assertEqual(j["combined"]["exact"][name], d.exact[k])
        # K* continuous and its discrete form at the servo period.
        kd = d.kstar_discrete
        self.assertAlmostEqual(kd["dt"], 1.0 / d.servo_rate_hz, places=15)
        self.assertEqual(kd["D"].shape, (3, 6))

    def test_kstar_is_k1_and_its_contour_velocity_is_the_hinf_of_one_axis(self):
        # On the paper's samples lambda = (1, 0, ...): K* = K1. Its contour axes (k_p, k_d) =
        # (1e7, 5e4) close eps'' = -k_p eps - k_d eps' + d, and d_n -> eps_dot_n is
        # s / (s^2 + k_d s + k_p), whose H-infinity norm is 1 / k_d at sqrt(k_p).
        d = self.design
        self.assertTrue(d.has_kstar)
        np.testing.assert_allclose(d.kstar["D"], d.samples[0]["K"]["D"], rtol=1e-12, atol=1e-6)
        kp, kd = 1e7, 5e4
        A = np.array([[0.0, 1.0], [-kp, -kd]])
        h = ccsynth.hinf(A, np.array([[0.0], [1.0]]), np.array([[0.0, 1.0]]), np.zeros((1, 1)))
        self.assertAlmostEqual(h["upper"] * kd, 1.0, places=9)
        k = d.spec_names.index("contour_velocity")
        self.assertAlmostEqual(d.exact[k] / h["upper"], 1.0, places=8)

    def test_outputs_on_disk_are_the_clis_outputs(self):
        with tempfile.TemporaryDirectory() as tmp:
            out = pathlib.Path(tmp) / "out"
            d = ccsynth.synthesize(PAPER, verify=False, output_dir=out, figures=False)
            names = sorted(pathlib.Path(f).name for f in d.written_files)
            self.assertEqual(names, ["design.json", "gains.h", "gains.json", "report.md"])
            j = json.loads((out / "design.json").read_text())
            self.assertEqual(j["combined"]["lambda"], json.loads(d.design_json())["combined"]["lambda"])

    def test_a_bad_key_is_an_input_error_naming_the_line_and_the_key(self):
        text = PAPER.read_text().replace("servo_rate_hz = 50000.0", "servo_rate_hz = -1.0")
        with self.assertRaises(ccsynth.InputError) as e:
            ccsynth.synthesize(text)
        self.assertIn("design.servo_rate_hz", str(e.exception))
        self.assertRegex(str(e.exception), r"<string>:\d+:\d+")
        with self.assertRaises(ccsynth.InputError):
            ccsynth.synthesize(12)

    def test_the_gil_is_released_while_a_design_runs(self):
        # A Python thread keeps counting while designs run in two other threads, one after the
        # other for 0.2 s each (a design of the paper's case takes about 10 ms). With the GIL
        # released the spinner runs about 5 times a millisecond (about 1000 times here); with
        # it held through each design it could run only between designs (a few times each).
        count = [0]
        stop = threading.Event()

        def spin():
            while not stop.is_set():
                count[0] += 1
                time.sleep(0)

        results = []

        def work():
            start = time.perf_counter()
            while True:
                results.append(ccsynth.synthesize(PAPER, verify=False))
                if time.perf_counter() - start >= 0.2:
                    return

        spinner = threading.Thread(target=spin)
        spinner.start()
        workers = [threading.Thread(target=work) for _ in range(2)]
        t0 = time.perf_counter()
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        elapsed = time.perf_counter() - t0
        stop.set()
        spinner.join()
        self.assertGreaterEqual(len(results), 2)
        for r in results:
            np.testing.assert_array_equal(r.exact, self.design.exact)
        self.assertGreater(count[0], 300,
                           f"the spinner ran {count[0]} times in {elapsed:.3f} s "
                           f"({len(results)} designs)")


class MachineAndSimulation(unittest.TestCase):
    def test_evaluate_gives_a_symmetric_positive_mass_matrix_and_inverse_jacobians(self):
        m = ccsynth.Machine()
        x = np.array([0.0, 0.0, 0.16, 0.0, np.deg2rad(46.0), 0.0])
        e = m.evaluate(x, np.array([1e-3, 0, 0, 0, 0.01, 0]), spindle_rpm=200000.0)
        M = e["M"]
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
        self.assertTrue(np.all(np.linalg.eigvalsh(M) > 0))
        np.testing.assert_allclose(e["J"] @ e["Jinv"], np.eye(6), atol=1e-9)
        self.assertEqual(e["singularity"], "ok")
        # Forward kinematics returns the pose from its actuator coordinates.
        fk = m.forward_kinematics(e["q_a"], x + np.array([1e-4, -1e-4, 1e-4, 1e-3, 1e-3, 1e-3]))
        np.testing.assert_allclose(fk["x"], x, atol=1e-10)
        self.assertIn("m_platform", m.parameters())

    def test_simulate_returns_the_traces_as_views_and_kstar_tracks_the_path(self):
        text = short_verification_text()
        d = ccsynth.synthesize(text, verify=True)
        self.assertIsNotNone(d.verified)
        run = ccsynth.simulate(design=d)
        self.assertEqual(run.status, "completed")
        tr = run.trace
        n = len(tr["t"])
        self.assertGreater(n, 200)
        self.assertEqual(tr["x"].shape, (n, 6))
        self.assertEqual(tr["eps"].shape, (n, 3))
        for a in tr.values():
            self.assertFalse(a.flags.owndata)  # a view into the C++ trace, not a copy
        self.assertLessEqual(np.max(tr["contour_true"]), run.max_contour_error_true * (1 + 1e-12))
        # The same run as the verification's K* run: same machine, law and path.
        vrun = d.verification_run
        self.assertEqual(run.max_contour_error_true, vrun.max_contour_error_true)
        np.testing.assert_array_equal(tr["contour_true"], vrun.trace["contour_true"])
        # A static gain (Table II's K1) runs too; a wrong shape is refused.
        K1 = np.array(tomllib.loads(text)["controllers"][0]["gain"], dtype=float)
        r1 = ccsynth.simulate(text, gain=K1, duration_s=0.1)
        self.assertEqual(r1.status, "completed")
        self.assertLess(r1.trace["t"][-1], 0.1 + 1e-9)
        with self.assertRaises(ccsynth.InputError):
            ccsynth.simulate(text, gain=np.ones((2, 6)))

    def test_a_campaign_runs_as_the_clis_and_its_numbers_are_the_draws(self):
        text = short_verification_text()
        d = ccsynth.synthesize(text, verify=True, campaign=3)
        c = d.campaign
        self.assertIsNotNone(c)
        self.assertEqual(c["draws"], 3)
        self.assertEqual(len(c["max_contour_error_true"]), 3)
        self.assertTrue(0 <= c["passed"] <= 3)
        lo, hi = c["pass_rate_interval"]
        self.assertTrue(0.0 <= lo <= c["passed"] / 3 <= hi <= 1.0)
        # design.json holds the same draws
        j = json.loads(d.design_json())["verification"]["campaign"]
        self.assertEqual([r["max_contour_error_true"] for r in j["results"]],
                         c["max_contour_error_true"])
        with self.assertRaises(ccsynth.InputError):
            ccsynth.synthesize(text, verify=False, campaign=3)
        with self.assertRaises(ccsynth.InputError):
            ccsynth.synthesize(text, campaign=0)

    def test_a_view_outlives_its_run_object(self):
        arr = ccsynth.simulate(short_verification_text(), gain=np.array(
            tomllib.loads(PAPER.read_text())["controllers"][0]["gain"], dtype=float),
            duration_s=0.05).trace["contour_true"]
        # The Run is gone from Python's names; the array keeps it alive.
        self.assertTrue(np.all(np.isfinite(arr)))
        self.assertGreater(arr.size, 10)


if __name__ == "__main__":
    unittest.main()

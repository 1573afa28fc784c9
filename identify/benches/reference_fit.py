#!/usr/bin/env python3
"""Reference for the identify bench: the same output-error fit in numpy + scipy.

The Rust bench (`cargo bench -p flexarm-identify --bench identify -- "reference problem"`)
exports its reference problem to `target/reference_fit/`: the locked model of the seed paper
(Eq. 6, tip locked to the sensor, with modal damping), four contact runs (one open-loop step,
three Eq. 9 force-control runs), the noise weights it used and its own result. This script
writes the same model in numpy -- mass, stiffness and damping from the modal data (Appendix A,
Eq. 6), zero-order-hold discretisation (Eq. 8, scipy.linalg.expm), Eq. 9 replayed from the
reference for the closed-loop runs, the logged torque for the step -- and fits the same five
parameters (log coordinates, as the Rust fitter) with scipy.optimize.least_squares
(Levenberg-Marquardt, forward differences), then prints both optima, both times and the ratio.

Install: `pip install numpy scipy`

Run:     `python3 identify/benches/reference_fit.py [target/reference_fit]`
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares


def load(folder):
    prob = json.loads((folder / "problem.json").read_text())
    runs = []
    for r in prob["runs"]:
        d = np.loadtxt(folder / r["file"], delimiter=",", skiprows=1)
        runs.append(dict(r, tau=d[:, 1], theta=d[:, 2], force=d[:, 3]))
    return prob, runs


class Model:
    """The locked model of the flexarm rig as a function of the five free parameters."""

    def __init__(self, prob):
        m = prob["modal"]
        self.a = m["a"]
        self.e = np.array(m["e"])
        self.c = np.array(m["c"])
        self.j = np.concatenate([[prob["length_m"]], m["y_tip"]])
        self.hub = prob["hub_inertia_kg_m2"]
        self.ms = prob["sensor_mass_kg"]
        self.length = prob["length_m"]
        self.ts = prob["sample_period_s"]
        self.n = len(self.e)

    def discrete(self, hz, zeta, ks):
        n = self.n
        omega = 2 * np.pi * np.asarray(hz)
        mm = np.zeros((n + 1, n + 1))
        kk = np.zeros((n + 1, n + 1))
        dd = np.zeros((n + 1, n + 1))
        mm[0, 0] = 2 * self.a + self.hub
        mm[0, 1:] = mm[1:, 0] = 2 * self.e
        mm[1:, 1:] = 2 * self.c
        kk[1:, 1:] = np.diag(omega**2)
        dd[1:, 1:] = np.diag(2 * np.asarray(zeta) * omega * 2 * np.diag(self.c))
        jj = np.outer(self.j, self.j)
        mm += self.ms * jj
        kk += ks * jj
        minv = np.linalg.inv(mm)
        nq = n + 1
        a = np.zeros((2 * nq, 2 * nq))
        a[:nq, nq:] = np.eye(nq)
        a[nq:, :nq] = -minv @ kk
        a[nq:, nq:] = -minv @ dd
        b = np.zeros(2 * nq)
        b[nq:] = minv[:, 0]
        # ZOH via the augmented exponential
        big = np.zeros((2 * nq + 1, 2 * nq + 1))
        big[: 2 * nq, : 2 * nq] = a
        big[: 2 * nq, 2 * nq] = b
        e = expm(big * self.ts)
        phi, gamma = e[: 2 * nq, : 2 * nq], e[: 2 * nq, 2 * nq]
        h_force = np.concatenate([ks * self.j, np.zeros(nq)])
        return phi, gamma, h_force, nq

    def simulate(self, run, hz, zeta, ks):
        phi, gamma, h, nq = self.discrete(hz, zeta, ks)
        n = len(run["tau"])
        x = np.zeros(2 * nq)
        theta = np.empty(n)
        force = np.empty(n)
        closed = run["closed_loop"]
        kf, kv, fd = run["kf"], run["kv"], run["f_d"]
        tau = run["tau"]
        for k in range(n):
            f = h @ x
            theta[k] = x[0]
            force[k] = f
            u = kf * (f - fd) - kv * x[nq] + self.length * fd if closed else tau[k]
            x = phi @ x + gamma * u
        return theta, force


def main():
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "target/reference_fit")
    prob, runs = load(folder)
    model = Model(prob)
    names = prob["free"]
    x0 = np.log([prob["start"][k] for k in names])
    sims = [0]
    sim_time = [0.0]

    def unpack(x):
        v = dict(zip(names, np.exp(x)))
        return [v["mode1_hz"], v["mode2_hz"]], [v["mode1_zeta"], v["mode2_zeta"]], v[
            "sensor_stiffness_n_per_m"
        ]

    def residuals(x):
        hz, zeta, ks = unpack(x)
        out = []
        for r in runs:
            t0 = time.perf_counter()
            th, f = model.simulate(r, hz, zeta, ks)
            sim_time[0] += time.perf_counter() - t0
            # The same blocks as the Rust problem: a signal without a noise weight (an
            # angle that spans too few encoder counts) is not fitted.
            if r["sigma_theta"] is not None:
                out.append((th - r["theta"]) / r["sigma_theta"])
            if r["sigma_force"] is not None:
                out.append((f - r["force"]) / r["sigma_force"])
        sims[0] += 1
        return np.concatenate(out)

    t0 = time.perf_counter()
    c0 = time.process_time()
    res = least_squares(residuals, x0, method="lm", diff_step=1e-5, max_nfev=40 * (len(x0) + 1))
    elapsed = time.perf_counter() - t0
    cpu = time.process_time() - c0
    rust = prob["rust"]
    samples = sum(len(r["tau"]) for r in runs)
    print(f"reference problem: {len(runs)} runs, {samples} samples, {len(names)} free parameters")
    print(f"{'parameter':<26} {'start':>14} {'scipy':>14} {'flexarm':>14} {'rel. diff':>10}")
    for k, v in zip(names, np.exp(res.x)):
        r = rust["params"][k]
        print(f"{k:<26} {prob['start'][k]:>14.6g} {v:>14.8g} {r:>14.8g} {v / r - 1:>+10.2e}")
    cost = 0.5 * float(res.fun @ res.fun)
    print(f"cost ½‖r‖²: scipy {cost:.6g}, flexarm {rust['cost']:.6g}")
    print(
        f"scipy.optimize.least_squares (lm): {elapsed:.3f} s wall ({cpu:.3f} s CPU), "
        f"{sims[0]} campaign simulations ({sims[0] * len(runs)} run simulations, "
        f"{sims[0] * len(runs) / sim_time[0]:.1f}/s), {100 * sim_time[0] / elapsed:.0f} % simulating, "
        f"status {res.status} ({res.message})"
    )
    runs_sims = sims[0] * len(runs)
    print(
        f"flexarm fit_campaign (LM):         {rust['elapsed_s']:.3f} s, {rust['run_simulations']} "
        f"run simulations ({rust['run_simulations'] / rust['simulate_s']:.1f}/s), "
        f"{100 * rust['simulate_s'] / rust['elapsed_s']:.0f} % simulating, status {rust['status']}"
    )
    print(
        f"ratio (scipy time / flexarm time): whole fit {elapsed / rust['elapsed_s']:.1f}x, "
        f"per run simulation {(sim_time[0] / runs_sims) / (rust['simulate_s'] / rust['run_simulations']):.1f}x"
    )
    # On a shared machine the wall time of this script grows with the load; its CPU time
    # does not (the Rust figures are wall times of a single thread, close to CPU time).
    print(
        f"ratio on scipy's CPU time: whole fit {cpu / rust['elapsed_s']:.1f}x, per run simulation "
        f"{(cpu * sim_time[0] / elapsed / runs_sims) / (rust['simulate_s'] / rust['run_simulations']):.1f}x"
    )


if __name__ == "__main__":
    main()

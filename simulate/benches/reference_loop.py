#!/usr/bin/env python3
"""Reference timings for the closed-loop locked 2-mode model (Eq. 8 + Eq. 9), same system as
the Rust bench: a plain numpy loop and scipy.signal.dlsim of the closed-loop system.

    pip install numpy scipy
    python3 simulate/benches/reference_loop.py PHI_GAMMA_H.json N_SAMPLES

Reads Φ, Γ, H (row-major) and the gains from the JSON file the bench writes, prints one JSON
object: ns per controller sample for each method and the final force (to check they agree).
"""
import json, sys, time
import numpy as np
from scipy import signal

cfg = json.load(open(sys.argv[1]))
n = int(sys.argv[2])
phi = np.array(cfg["phi"]).reshape(6, 6)
gam = np.array(cfg["gamma"])
h = np.array(cfg["h"])
kf, kv, fd, l = cfg["kf"], cfg["kv"], cfg["fd"], cfg["length_m"]

def numpy_loop():
    x = np.zeros(6)
    out = np.empty(n)
    for k in range(n):
        f = h @ x
        out[k] = f
        u = kf * (f - fd) - kv * x[3] + l * fd
        x = phi @ x + gam * u
    return out

# Closed loop as one LTI system driven by the constant f_d: x+ = (Φ + Γ K) x + Γ (l − K_f) f_d.
K = kf * h.copy(); K[3] -= kv
acl = phi + np.outer(gam, K)
bcl = (gam * (l - kf)).reshape(6, 1)
sys_d = (acl, bcl, h.reshape(1, 6), np.zeros((1, 1)), cfg["sample_period_s"])
u = np.full((n, 1), fd)

def dlsim():
    _, y, _ = signal.dlsim(sys_d, u)
    return y[:, 0]

res = {}
for name, fn, reps in (("numpy_loop", numpy_loop, 1), ("scipy_dlsim", dlsim, 5)):
    fn()
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter(); y = fn(); best = min(best, time.perf_counter() - t0)
    res[name + "_ns_per_sample"] = best / n * 1e9
    res[name + "_final_force_n"] = float(y[-1])
print(json.dumps(res))

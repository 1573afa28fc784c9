#!/usr/bin/env python3
"""Independent cross-check of `flexarm spectrum` on the Krauss swept sines
(../shared/realdata/krauss-slfr/): time-domain ARX models of the motor command `v` to the
tip accelerometer `a`, least squares over all ten runs, and the poles they imply.

    pip install numpy scipy
    python3 scripts/krauss_crosscheck.py [DATA_DIR]

The frequency-domain estimate (Welch, instrumental variable) and this parametric one share
no code and make different assumptions (ARX: equation-error noise, a fixed model order), so
agreement on the lightly damped pole is evidence for both. The direct ARX fit ignores the
feedback (the logs are a closed position loop around the motor, `v = C(z)(u - theta)`), which
is acceptable here because the output noise is tiny (coherence above 0.99 in the swept band).
It also prints the controller fit that shows the loop is closed.
"""
import glob, os, sys
import numpy as np
from scipy import signal

DATA = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
    os.path.dirname(__file__), "..", "..", "shared", "realdata", "krauss-slfr")
FS = 500.0
runs = [np.loadtxt(f, comments="#") for f in sorted(glob.glob(os.path.join(DATA, "swept*-0-10hz.txt")))]
if not runs:
    sys.exit(f"no swept*-0-10hz.txt in {DATA}")

# 1. The loop is closed: v[k] is a linear filter of e = u - theta (few taps, residual ~ counts).
rows, rhs = [], []
for d in runs:
    t, n, u, v, th, a = d.T
    e = u - th
    for k in range(4, len(t)):
        if abs(v[k]) < 200:  # skip saturated samples
            rows.append([e[k], e[k-1], e[k-2], e[k-3], v[k-1], v[k-2], v[k-3]])
            rhs.append(v[k])
c, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
res = np.array(rhs) - np.array(rows) @ c
print(f"controller v = C(z)(u - theta): residual rms {res.std():.3f} counts of v rms {np.std(rhs):.1f}")

# 2. ARX(n, n) from v to a on the data decimated to 50 Hz (at 500 Hz a 3 Hz mode sits too
#    close to z = 1 for an equation-error fit), pooled; poles -> (f_n, zeta) of the
#    continuous equivalent. Equation-error ARX is biased by coloured noise: a rough check of
#    the frequencies, not a reference for the damping.
Q = 10
fs = FS / Q
for na in (4, 5, 6):
    rows, rhs = [], []
    for d in runs:
        t, n, u, v, th, a = d.T
        vd = signal.decimate(v, Q, ftype="fir", zero_phase=True)
        ad = signal.decimate(a, Q, ftype="fir", zero_phase=True)
        for k in range(na, len(vd)):
            rows.append([-ad[k - i] for i in range(1, na + 1)] + [vd[k - i] for i in range(0, na + 1)])
            rhs.append(ad[k])
    p, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    s = np.log(np.roots(np.r_[1.0, p[:na]]).astype(complex)) * fs
    modes = sorted((round(float(abs(x)) / (2 * np.pi), 2), round(float(-x.real / abs(x)), 3))
                   for x in s if x.imag > 0)
    print(f"ARX({na},{na}) v -> a at {fs:.0f} Hz: complex poles (f_n Hz, zeta): {modes}")

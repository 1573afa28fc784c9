#!/usr/bin/env python3
"""Scores flexarm on the foreign campaigns (../shared/foreign/: written by another simulator,
each folder with its truth.json) as a new user would run it, standard library only.

    cargo build --release
    python3 scripts/foreign_check.py [--bin target/release/flexarm] [--identify] [--diagnose]
                                     [--only NAME,NAME] [DIR]

--identify: `flexarm identify DIR --rig paper --effects TRUE --json`, each true parameter's
  relative error (the delay in samples) against the issue-5 tolerance.
--diagnose: `flexarm diagnose DIR --rig paper --json`, the named effects against the hidden
  set, the baseline's and the final held-out fit %, and which score decided (when reported).
Neither flag: both. Prints one line per campaign and the totals; the exit code is 0 either
way (a measurement, not a test).
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def tolerance(name):
    if name == "actuation_delay_s":
        return 0.5
    if name == "sensor_filter_hz":
        return 0.15
    if name.endswith("_hz"):
        return 0.01
    if name.endswith("_zeta"):
        return 0.2
    if name.startswith("friction_static") or name.startswith("friction_coulomb"):
        return 0.1
    if name == "sensor_stiffness_n_per_m":
        return 0.03
    return float("inf")


def error(name, v, t, ts=1e-3):
    if name == "actuation_delay_s":
        return (v - t) / ts
    return v / t - 1.0


def run(cmd):
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.time() - t0
    if p.returncode != 0:
        return None, dt, p.stderr.strip().splitlines()[-1:] or ["exit %d" % p.returncode]
    return json.loads(p.stdout), dt, None


def identify(binary, d, truth):
    effects = truth["hidden_effects"]
    cmd = [binary, "identify", d, "--rig", "paper", "--json"]
    if effects:
        cmd += ["--effects", ",".join(effects)]
    out, dt, err = run(cmd)
    if out is None:
        return False, "error: %s (%.1f s)" % (err[0], dt)
    params = out.get("params", {})
    parts, ok = [], True
    for name, t in sorted(truth["truth"].items()):
        if name not in params:
            parts.append("%s absent" % name)
            ok = False
            continue
        e = error(name, params[name], t)
        within = abs(e) <= tolerance(name)
        ok &= within
        unit = " smp" if name == "actuation_delay_s" else " %"
        shown = e if name == "actuation_delay_s" else 100 * e
        parts.append("%s %+.2f%s%s" % (name, shown, unit, "" if within else " (out)"))
    fit = out.get("fit_percent")
    return ok, "%s; fit %.1f %%, %.1f s" % ("; ".join(parts), fit or float("nan"), dt)


def diagnose(binary, d, truth):
    out, dt, err = run([binary, "diagnose", d, "--rig", "paper", "--json"])
    if out is None:
        return False, "error: %s (%.1f s)" % (err[0], dt)
    named = sorted(c.get("name", "?") for c in out.get("effects", []))
    hidden = sorted(truth["hidden_effects"])
    ok = named == hidden
    base = out.get("baseline", {}).get("fit_percent")
    final = out.get("final", {}).get("fit_percent")
    score = out.get("score")
    return ok, "named [%s] hidden [%s]; held-out %.1f -> %.1f %%%s, %.1f s" % (
        ",".join(named), ",".join(hidden), base if base is not None else float("nan"),
        final if final is not None else float("nan"),
        "; score %s" % score if score else "", dt)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", nargs="?", default=os.path.join(HERE, "..", "..", "shared", "foreign"))
    ap.add_argument("--bin", default=os.path.join(HERE, "..", "target", "release", "flexarm"))
    ap.add_argument("--identify", action="store_true")
    ap.add_argument("--diagnose", action="store_true")
    ap.add_argument("--only", default="")
    a = ap.parse_args()
    if not (a.identify or a.diagnose):
        a.identify = a.diagnose = True
    if not os.path.exists(a.bin):
        sys.exit("no binary at %s (cargo build --release, or --bin PATH)" % a.bin)
    only = set(x for x in a.only.split(",") if x)
    dirs = sorted(p for p in glob.glob(os.path.join(a.dir, "*")) if os.path.isfile(os.path.join(p, "truth.json")))
    if not dirs:
        sys.exit("no campaign with a truth.json under %s" % a.dir)
    tally = {"identify": [0, 0], "diagnose": [0, 0]}
    for d in dirs:
        name = os.path.basename(d)
        if only and name not in only:
            continue
        truth = json.load(open(os.path.join(d, "truth.json")))
        for kind, f in (("identify", identify), ("diagnose", diagnose)):
            if not getattr(a, kind):
                continue
            ok, line = f(a.bin, d, truth)
            tally[kind][0] += ok
            tally[kind][1] += 1
            print("%-24s %-8s %s %s" % (name, kind, "ok  " if ok else "MISS", line), flush=True)
    for kind, (ok, n) in tally.items():
        if n:
            print("%s: %d/%d" % (kind, ok, n))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Regression table of the float filter on the generator presets.

For every preset host_sim/scenarios/*.scn (or those named) and every seed,
this runs `host_sim generate` and `host_sim replay --truth` with the
default replay options and collects, from summary.json:

  final     final residual / noise floor (all valid samples, final estimate)
  online    online residual (estimate of the moment) / noise floor
  beyond    parameters beyond 3 sigma of the truth
  nd        parameters not determined
  conv      converged at the end (1/0)
  rej       samples rejected, spikes among them (MAGCAL_REJ_SPIKE)
  anees     mean squared z of the parameters the truth lists (NEES / n;
            about 1 when the covariance is right; one run's figure spreads
            as chi-square / n: for 18 parameters 5-95 % is 0.52-1.60)
  late      readings the filter found to be spikes after it used them

Usage:
  tools/adapt_presets.py [--host-sim PATH] [--seeds 1-4] [--jobs 2]
                         [--presets NAME...] [--work DIR]
                         [--save FILE.json] [--compare BASE.json]
                         [--tolerance 0.01] [--skip NAME...]

--compare prints, per row, the change against a saved table and marks a
row WORSE when final or online grew by more than --tolerance (relative),
or beyond, nd grew, or conv fell; the exit status is 1 if any row is
worse. Nothing in the tree is written (outputs go under --work, default a
temporary folder).
"""
import argparse
import concurrent.futures
import glob
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
FIELDS = ("final", "online", "beyond", "nd", "conv", "rej", "spikes", "anees", "late")


def parse_seeds(text):
    seeds = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-", 1)
            seeds.extend(range(int(lo), int(hi) + 1))
        else:
            seeds.append(int(part))
    return seeds


def run_one(host_sim, scn, seed, work, extra):
    name = os.path.splitext(os.path.basename(scn))[0]
    base = os.path.join(work, "%s_%d" % (name, seed))
    log, truth, out = base + ".csv", base + ".json", base + "_out"
    subprocess.run([host_sim, "generate", scn, "--seed", str(seed), "--log", log, "--truth", truth],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    subprocess.run([host_sim, "replay", log, "--truth", truth, "--no-plots", "--quiet", "--out", out] + extra,
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    with open(os.path.join(out, "summary.json")) as fh:
        s = json.load(fh)
    floor = s["truth"]["noise_floor_nT"]
    res = s["residual_rms_nT"]
    rej = s.get("rejected", {})
    total_rej = s["samples"] - s["used"]
    row = {
        "preset": name,
        "seed": seed,
        "final": res["final"] / floor,
        "online": res["online"] / floor,
        "beyond": int(s["truth"]["beyond_3_sigma"]),
        "nd": len(s.get("not_determined", [])),
        "conv": 1 if s["converged"] else 0,
        "rej": total_rej,
        "spikes": rej.get("MAGCAL_REJ_SPIKE", 0) if isinstance(rej, dict) else 0,
        "anees": anees(s["truth"].get("z", {})),
        "late": int(s.get("adapt", {}).get("late_spikes", 0) or 0),
    }
    for f in (log, truth):
        os.remove(f)
    return row


def anees(z):
    vals = [v for v in z.values() if isinstance(v, (int, float)) and v == v]
    return sum(v * v for v in vals) / len(vals) if vals else float("nan")


def worse(row, ref, tol):
    why = []
    for k in ("final", "online"):
        if row[k] > ref[k] * (1.0 + tol):
            why.append(k)
    for k in ("beyond", "nd"):
        if row[k] > ref[k]:
            why.append(k)
    if row["conv"] < ref["conv"]:
        why.append("conv")
    return why


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host-sim", default=os.path.join(ROOT, "build", "host", "host_sim", "host_sim"))
    ap.add_argument("--seeds", default="1-4")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--presets", nargs="*")
    ap.add_argument("--skip", nargs="*", default=[])
    ap.add_argument("--work")
    ap.add_argument("--save")
    ap.add_argument("--compare")
    ap.add_argument("--tolerance", type=float, default=0.01)
    ap.add_argument("replay_args", nargs=argparse.REMAINDER, help="after --: extra replay options")
    a = ap.parse_args()
    extra = [x for x in a.replay_args if x != "--"]
    scns = sorted(glob.glob(os.path.join(ROOT, "host_sim", "scenarios", "*.scn")))
    if a.presets:
        scns = [p for p in scns if os.path.splitext(os.path.basename(p))[0] in a.presets]
    scns = [p for p in scns if os.path.splitext(os.path.basename(p))[0] not in a.skip]
    seeds = parse_seeds(a.seeds)
    work = a.work or tempfile.mkdtemp(prefix="adapt_presets_")
    os.makedirs(work, exist_ok=True)
    jobs = [(scn, seed) for scn in scns for seed in seeds]
    rows = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as ex:
        futs = [ex.submit(run_one, a.host_sim, scn, seed, work, extra) for scn, seed in jobs]
        for fu in futs:
            rows.append(fu.result())
    ref = {}
    if a.compare:
        with open(a.compare) as fh:
            for r in json.load(fh):
                ref[(r["preset"], r["seed"])] = r
    bad = 0
    print("%-16s %4s %7s %7s %6s %3s %4s %5s %6s %6s %4s  %s" %
          ("preset", "seed", "final", "online", "beyond", "nd", "conv", "rej", "spikes", "anees", "late",
           "against base"))
    for r in rows:
        note = ""
        b = ref.get((r["preset"], r["seed"]))
        if b is not None:
            note = "final %+.3f online %+.3f beyond %+d nd %+d conv %+d" % (
                r["final"] - b["final"], r["online"] - b["online"], r["beyond"] - b["beyond"], r["nd"] - b["nd"],
                r["conv"] - b["conv"])
            why = worse(r, b, a.tolerance)
            if why:
                bad += 1
                note += "  WORSE: " + ",".join(why)
        print("%-16s %4d %7.3f %7.3f %6d %3d %4d %5d %6d %6.2f %4d  %s" %
              (r["preset"], r["seed"], r["final"], r["online"], r["beyond"], r["nd"], r["conv"], r["rej"],
               r["spikes"], r.get("anees", float("nan")), r.get("late", 0), note))
    if a.save:
        with open(a.save, "w") as fh:
            json.dump(rows, fh, indent=1)
    if a.compare:
        print("%d of %d rows worse than %s" % (bad, len(rows), a.compare))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

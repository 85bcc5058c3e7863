#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Branch coverage of the flight sources from a gcovr JSON report.

Prints the branch coverage per source file and per group, lists every
branch outcome never taken keyed by file, function and the source text of
its line (not the line number: the sources move), and checks them against
the justified exceptions (tools/coverage_exceptions.txt):

  tools/coverage_branches.py REPORT[,REPORT...] ROOT EXCEPTIONS [floor ...]

(REPORT: gcovr JSON; several, comma-separated, are merged.)

A floor is GROUP:PERCENT (branches) or GROUP:lines:PERCENT. Exit 3 when a
group is below a floor, when an uncovered branch is not listed (beyond
MAX_UNLISTED, an argument unlisted:N, default 0), or when a listed entry
matches no uncovered branch any more (stale: the branch is covered or its
source changed; remove or update the entry). COVERAGE_FLOORS=0 in the
environment reports without failing.

Exceptions file: one entry per line, fields separated by " | ":
  file | function | source text of the line (stripped) | outcomes | category | why
"outcomes" is the number of never-taken outcomes the entry allows on
lines of that text in that function (identical lines add up). Lines
starting with # and blank lines are ignored.
"""
import json
import os
import sys

GROUPS = ("float", "batch", "vbatch", "q31", "q31_math", "igrf", "total")
CATEGORIES = ("guarantee", "defensive", "numeric", "compiler", "target", "untested")
# Refused: a never-taken outcome of new code gets a test or its honest
# category when the code lands, not a placeholder.
REFUSED = {"new": "category 'new' is not accepted: add a test that takes the outcome, or give it its honest "
                  "category (guarantee, defensive, numeric, compiler, target; untested for reachable work left)"}


def group(name):
    base = os.path.basename(name)
    if base == "magcal_batch.c":
        return "batch"
    if base == "magcal_vbatch.c":
        return "vbatch"
    if base == "magcal_q31.c":
        return "q31"
    if base == "magcal_q31_math.c":
        return "q31_math"
    if base.startswith("magcal_igrf"):
        return "igrf"
    return "float"  # the float filter and the integer core it shares


def norm(text):
    return " ".join(text.split())


def function_of(funcs, line):
    best = "?"
    best_line = -1
    for fn in funcs:
        if best_line < fn["lineno"] <= line:
            best, best_line = fn["name"], fn["lineno"]
    return best


def load_exceptions(path):
    entries = {}
    errors = []
    if not os.path.exists(path):
        return entries, errors
    with open(path, encoding="utf-8") as fh:
        for num, raw in enumerate(fh, 1):
            line = raw.rstrip("\n")
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            raw_parts = line.split(" | ")
            # the source text may itself contain " | ": it is everything
            # between the function and the last three fields
            parts = [p.strip() for p in raw_parts[:2]] + [" | ".join(raw_parts[2:-3])] + \
                [p.strip() for p in raw_parts[-3:]] if len(raw_parts) >= 6 else []
            if len(parts) == 6 and parts[4] in REFUSED:
                errors.append(f"{path}:{num}: {REFUSED[parts[4]]}")
                continue
            if len(parts) != 6 or not parts[3].isdigit() or parts[4] not in CATEGORIES or not parts[5]:
                errors.append(f"{path}:{num}: malformed entry (file | function | source | outcomes | category | why)")
                continue
            key = (parts[0], parts[1], norm(parts[2]))
            if key in entries:
                errors.append(f"{path}:{num}: duplicate entry")
                continue
            entries[key] = [int(parts[3]), parts[4], num]
    return entries, errors


def merge(reports):
    """Several gcovr JSON reports (one per scalar flavour: gcovr 5.2 cannot
    merge a file whose functions sit at other lines in each flavour, e.g.
    one definition per flavour under #if) as one: counts add up per line
    and per branch outcome."""
    files = {}
    for rep in reports:
        for f in rep["files"]:
            t = files.setdefault(f["file"], {"file": f["file"], "functions": [], "lines": {}})
            t["functions"].extend(f.get("functions", []))
            for ln in f["lines"]:
                n = ln["line_number"]
                cur = t["lines"].get(n)
                if cur is None:
                    t["lines"][n] = {"line_number": n, "count": ln["count"],
                                     "gcovr/noncode": ln.get("gcovr/noncode", False),
                                     "gcovr/excluded": ln.get("gcovr/excluded", False),
                                     "branches": [dict(b) for b in ln.get("branches", [])]}
                    continue
                cur["count"] += ln["count"]
                cur["gcovr/noncode"] = cur["gcovr/noncode"] and ln.get("gcovr/noncode", False)
                br = ln.get("branches", [])
                for i, b in enumerate(br):
                    if i < len(cur["branches"]):
                        cur["branches"][i]["count"] += b["count"]
                    else:
                        cur["branches"].append(dict(b))
    out = []
    for f in files.values():
        f["lines"] = [f["lines"][k] for k in sorted(f["lines"])]
        out.append(f)
    return {"files": out}


def main():
    reports, root, exc_path = sys.argv[1].split(","), sys.argv[2], sys.argv[3]
    floors = {}
    max_unlisted = 0
    for a in sys.argv[4:]:
        f = a.split(":")
        if f[0] == "unlisted":
            max_unlisted = int(f[1])
        elif len(f) == 3 and f[1] == "lines":
            floors[(f[0], "lines")] = float(f[2])
        else:
            floors[(f[0], "branches")] = float(f[1])
    check = os.environ.get("COVERAGE_FLOORS", "1") != "0"
    data = merge([json.load(open(r)) for r in reports])
    tot = {}
    per_file = []
    missing = {}  # (file, function, text) -> outcomes never taken
    for f in sorted(data["files"], key=lambda x: x["file"]):
        rel = os.path.relpath(os.path.join(root, f["file"]), root) if not os.path.isabs(f["file"]) else os.path.relpath(f["file"], root)
        g = group(rel)
        try:
            src = open(os.path.join(root, rel), encoding="utf-8").read().split("\n")
        except OSError:
            src = []
        fl = [0, 0, 0, 0]  # lines covered, lines, branches taken, branches
        for ln in f["lines"]:
            if ln.get("gcovr/noncode") or ln.get("gcovr/excluded"):
                continue
            fl[1] += 1
            fl[0] += ln["count"] > 0
            br = ln.get("branches", [])
            taken = sum(1 for b in br if b["count"] > 0)
            fl[2] += taken
            fl[3] += len(br)
            if taken < len(br):
                n = ln["line_number"]
                text = norm(src[n - 1]) if 0 < n <= len(src) else "?"
                key = (rel, function_of(f.get("functions", []), n), text)
                missing[key] = missing.get(key, 0) + len(br) - taken
        per_file.append((rel, fl))
        for k in (g, "total"):
            c = tot.setdefault(k, [0, 0, 0, 0])
            for i in range(4):
                c[i] += fl[i]

    def pct(a, b):
        return 100.0 * a / b if b else 100.0

    print("\nCoverage per flight source (host tests, both scalar flavours merged):")
    print(f"  {'file':26s} {'lines':>17s} {'branches':>17s}")
    for rel, fl in per_file:
        if fl[1] == 0:
            continue
        print(f"  {rel:26s} {fl[0]:5d}/{fl[1]:5d} {pct(fl[0], fl[1]):5.1f} % {fl[2]:5d}/{fl[3]:5d} {pct(fl[2], fl[3]):5.1f} %")

    exc, errors = load_exceptions(exc_path)
    exc_name = os.path.relpath(exc_path, root) if os.path.isabs(exc_path) else exc_path
    unlisted = []
    over = []
    used = set()
    for key, n in sorted(missing.items()):
        e = exc.get(key)
        if e is None:
            unlisted.append((key, n))
            continue
        used.add(key)
        if n > e[0]:
            over.append((key, n, e[0]))
    stale = [(k, v) for k, v in exc.items() if k not in used]
    justified = {}
    for key in used:
        e = exc[key]
        justified[e[1]] = justified.get(e[1], 0) + min(missing[key], e[0])

    print("\nCoverage per group (floors: tools/coverage.sh FLOORS):")
    bad = 0
    for g in GROUPS:
        if g not in tot:
            continue
        lc, ln, bc, bn = tot[g]
        lf = floors.get((g, "lines"), 0.0)
        bf = floors.get((g, "branches"), 0.0)
        low = (pct(lc, ln) < lf) or (pct(bc, bn) < bf)
        bad |= check and low
        print(f"  {g:9s} lines {lc:5d}/{ln:5d} {pct(lc, ln):5.1f} % (floor {lf:4.1f})"
              f"  branches {bc:5d}/{bn:5d} {pct(bc, bn):5.1f} % (floor {bf:4.1f}){'  BELOW A FLOOR' if low else ''}")

    n_missing = sum(missing.values())
    n_unlisted = sum(n for _, n in unlisted) + sum(n - m for _, n, m in over)
    print(f"\nBranch outcomes never taken: {n_missing}; justified in {exc_name}: "
          f"{n_missing - n_unlisted} ({', '.join(f'{c} {justified[c]}' for c in CATEGORIES if c in justified) or 'none'}); "
          f"not justified: {n_unlisted} (allowed {max_unlisted})")
    if unlisted or over:
        print("Not justified (as entries of the list; fill in category and why):")
        for (rel, fn, text), n in unlisted:
            print(f"  {rel} | {fn} | {text} | {n} | ? | ?")
        for (rel, fn, text), n, m in over:
            print(f"  {rel} | {fn} | {text} | {n} | ? | ? (listed with {m})")
    if stale:
        print("Stale exceptions (no such uncovered branch any more: covered, or the source changed):")
        for (rel, fn, text), e in stale:
            print(f"  {exc_name}:{e[2]}: {rel} | {fn} | {text}")
    for e in errors:
        print(e)
    if check and (n_unlisted > max_unlisted or stale or errors):
        bad = 1
    sys.exit(3 if bad else 0)


if __name__ == "__main__":
    main()

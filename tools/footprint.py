#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Footprint and instruction-count report of the flight library.

For each target (toolchains/*.cmake, plus the host), scalar type, model
size (MAGCAL_MAX_MODEL 9, 12, 18) and term states (MAGCAL_MAX_TERMS 0, 3, 6,
9, 12: the temperature and auxiliary-input terms of issue 14, enabled in
their order by the step driver; rows "18 + 6") this builds the flight libraries and the
firmware images of cross/ (through the wrapper project cross/footprint) and
measures:

  code     text + read-only data of libmagcal.a (filter) and of
           libmagcal.a + libmagcal_igrf.a (filter + IGRF), bytes (`size`)
  linked   growth of a minimal firmware image when it calls the library
           (fw_init_step: config_default + init + step only; fw_min: the
           whole API; fw_min_igrf: plus one IGRF evaluation; each minus
           fw_empty): the library after --gc-sections plus the libgcc/libm
           routines it pulls in
  static   .data + .bss of the libraries (the flight code has no globals)
  state    sizeof(magcal_filter_t), read from a probe object
  stack    worst-case stack depth of magcal_step: the deepest path of the
           call graph (-fcallgraph-info=su) with the frame sizes of the
           .su data; calls into libgcc/libm are listed, counted as 0
  stack_m  stack actually used by magcal_step (with libgcc/libm) over the
           measured steps: the driver paints the free stack and takes the
           lowest word written, relative to SP at the call (cross/fw_step.c)
  insn     guest instructions per magcal_step after convergence, mean and
           maximum over the measured steps, exact, counted by the QEMU
           plugin cross/plugin/insn_between.c (marker overhead removed)
  checks   cross/check-image.sh: no heap/printf symbols; no FPU
           instructions (no-FPU targets); no double helpers (float on
           single-precision FPU targets)

Usage:
  tools/footprint.py [--out DIR] [--models 9 12 18] [--terms 0 6 12]
                     [--targets NAME...] [--jobs N] [--markdown FILE] [--csv FILE]
Targets: cortex-m4f cortex-m7 cortex-m7-double cortex-m0plus rv32imac
rv32imafc host host-double. The build trees, the plugin and the Debian
source downloads it needs are cached under --out (default
/tmp/build-footprint). Needs the cross toolchains and QEMU of docs/targets.md.
"""
import argparse
import csv
import os
import re
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# name: (toolchain file or None for the host, scalar, qemu command or None, fpu, arch)
TARGETS = {
    "cortex-m4f": ("cortex-m4f", "float", ["qemu-system-arm", "-M", "mps2-an386"], "sp", "arm"),
    "cortex-m7": ("cortex-m7", "float", ["qemu-system-arm", "-M", "mps2-an500"], "dp", "arm"),
    "cortex-m7-double": ("cortex-m7", "double", ["qemu-system-arm", "-M", "mps2-an500"], "dp", "arm"),
    "cortex-m0plus": ("cortex-m0plus", "float", ["qemu-system-arm", "-M", "mps2-an385"], "none", "arm"),
    "rv32imac": ("rv32imac", "float",
                 ["qemu-system-riscv32", "-M", "virt", "-cpu", "rv32", "-bios", "none"],
                 "none", "riscv"),
    "rv32imafc": ("rv32imafc", "float",
                  ["qemu-system-riscv32", "-M", "virt", "-cpu", "rv32,d=false", "-bios", "none"],
                  "sp", "riscv"),
    "host": (None, "float", None, "host", "host"),
    "host-double": (None, "double", None, "host", "host"),
}
DEFAULT_TARGETS = list(TARGETS)
QEMU_COMMON = ["-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native"]
TOOLS = {"arm": "arm-none-eabi-", "riscv": "riscv64-unknown-elf-", "host": ""}


def run(cmd, cwd=None, env=None, check=True):
    p = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       universal_newlines=True)
    if check and p.returncode != 0:
        sys.stderr.write("command failed (%d): %s\n%s\n" % (p.returncode, " ".join(cmd), p.stdout[-4000:]))
        raise RuntimeError("command failed")
    return p


def member_sizes(tool, archive):
    """{object name: text} of each member of a static library."""
    out = run([tool + "size", archive]).stdout.strip().splitlines()[1:]
    res = {}
    for line in out:
        f = line.split()
        res[f[5]] = int(f[0])
    return res


def size_of(tool, files):
    """text (code + read-only data), data, bss summed over files (size -t)."""
    out = run([tool + "size", "-t"] + files).stdout.strip().splitlines()
    f = out[-1].split()
    return int(f[0]), int(f[1]), int(f[2])


def sizeof_filter(tool, build, flavour):
    """sizeof(magcal_filter_t): compile a probe object, read its symbol size."""
    gen = os.path.join(build, "magcal", "generated", flavour)
    probe_c = os.path.join(build, "sizeof_probe.c")
    probe_o = os.path.join(build, "sizeof_probe.o")
    with open(probe_c, "w") as f:
        f.write('#include "magcal/magcal.h"\nchar magcal_sizeof_probe[sizeof(magcal_filter_t)];\n')
    cache = open(os.path.join(build, "CMakeCache.txt")).read()
    flags = re.search(r"^CMAKE_C_FLAGS:STRING=(.*)$", cache, re.M).group(1).split()
    flags = [x for x in flags if not x.startswith("-fcallgraph")]
    run([(tool + "gcc") if tool else "cc", "-std=c99", "-c"] + flags +
        ["-I", os.path.join(ROOT, "include"), "-I", gen, probe_c, "-o", probe_o])
    out = run([tool + "nm", "-S", probe_o]).stdout
    m = re.search(r"^[0-9a-f]+ ([0-9a-f]+) \w magcal_sizeof_probe$", out, re.M)
    return int(m.group(1), 16)


def parse_ci(files):
    """Call graph and frame sizes from gcc's -fcallgraph-info=su .ci files."""
    frames, edges, names = {}, {}, {}
    node_re = re.compile(r'node: \{ title: "([^"]*)" label: "([^"]*)"')
    edge_re = re.compile(r'edge: \{ sourcename: "([^"]*)" targetname: "([^"]*)"')
    for fn in files:
        text = open(fn).read()
        for title, label in node_re.findall(text):
            parts = label.split("\\n")
            names[title] = parts[0]
            m = re.search(r"(\d+) bytes \((static|dynamic|dynamic,bounded)\)", label)
            if m:
                frames[title] = (int(m.group(1)), m.group(2))
        for src, dst in edge_re.findall(text):
            edges.setdefault(src, set()).add(dst)
    # Unify: a call to "magcal_la_x" (external in one unit) resolves to the
    # node that defines it in another unit ("path:magcal_la_x" or "magcal_la_x").
    by_name = {}
    for title in frames:
        by_name.setdefault(names.get(title, title), title)
    return frames, edges, names, by_name


def worst_stack(frames, edges, names, by_name, root_name):
    root = by_name.get(root_name)
    if root is None:
        return None, [], set(), False
    memo, external = {}, set()
    dynamic = [False]

    def resolve(t):
        if t in frames:
            return t
        return by_name.get(names.get(t, t), by_name.get(t))

    def depth(t, stack):
        t2 = resolve(t)
        if t2 is None:
            external.add(names.get(t, t))
            return 0, []
        if t2 in memo:
            return memo[t2]
        if t2 in stack:
            raise RuntimeError("recursion through %s" % names.get(t2, t2))
        own, kind = frames[t2]
        if kind != "static":
            dynamic[0] = True
        best, path = 0, []
        for d in sorted(edges.get(t2, ())):
            dd, pp = depth(d, stack | {t2})
            if dd > best:
                best, path = dd, pp
        memo[t2] = (own + best, [names.get(t2, t2)] + path)
        return memo[t2]

    total, path = depth(root, frozenset())
    return total, path, external, dynamic[0]


def qemu_run(cmd, timeout=600):
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True,
                       timeout=timeout)
    return p.returncode, p.stdout


def measure(name, model, args, plugin, terms=0):
    tc, scalar, qemu, fpu, arch = TARGETS[name]
    tool = TOOLS[arch]
    flavour = "f64" if scalar == "double" else "f32"
    vec = args.vector if terms else 0
    build = os.path.join(args.out, "%s-m%d%s%s%s" % (name, model, "-t%d" % terms if terms else "",
                                                     "-v%d" % vec if vec else "",
                                                     args.opt.replace("-", "_") if args.opt else ""))
    env = dict(os.environ)
    # Extra flags through CFLAGS: -DCMAKE_C_FLAGS would replace the
    # toolchain's CPU flags.
    env["CFLAGS"] = "-fcallgraph-info=su"
    cfg = ["cmake", "-S", os.path.join(ROOT, "cross", "footprint"), "-B", build,
           "-DMAGCAL_SCALAR=" + scalar, "-DMAGCAL_MAX_MODEL=%d" % model, "-DMAGCAL_MAX_TERMS=%d" % terms,
           "-DCMAKE_BUILD_TYPE=Release", "-DMAGCAL_FW_VECTOR=%d" % vec]
    if args.opt:
        cfg.append("-DCMAKE_C_FLAGS_RELEASE=%s -DNDEBUG" % args.opt)
    if tc:
        cfg.append("-DCMAKE_TOOLCHAIN_FILE=" + os.path.join(ROOT, "toolchains", tc + ".cmake"))
    if not os.path.exists(os.path.join(build, "CMakeCache.txt")):
        run(cfg, env=env)
    run(["cmake", "--build", build, "-j", str(args.jobs)], env=env)

    row = {"target": name, "scalar": scalar, "model": model, "terms": terms, "vector": vec}
    lib = os.path.join(build, "magcal", "libmagcal.a")
    igrf = os.path.join(build, "magcal", "libmagcal_igrf.a")
    t, d, b = size_of(tool, [lib])
    members = member_sizes(tool, lib)
    # The filter proper (every member but the batch: src/magcal_filter.c and
    # the files it uses, the integer core, linalg); the batch solver
    # (magcal_batch.c), in the same library, is counted on its own.
    row["code_filter"] = sum(v for k, v in members.items() if not k.startswith("magcal_batch"))
    row["code_batch"] = sum(v for k, v in members.items() if k.startswith("magcal_batch"))
    row["static_filter"] = d + b
    if os.path.exists(igrf):
        t2, d2, b2 = size_of(tool, [igrf])
        row["code_igrf"] = t2
        row["code_filter_igrf"] = row["code_filter"] + t2
        row["static_filter_igrf"] = d + b + d2 + b2
    row["state"] = sizeof_filter(tool, build, flavour)

    ci = []
    # the flavour's own objects and the integer core built into it
    for lib_dir in ("magcal_%s.dir" % flavour, "magcal_core.dir", "magcal_version_obj.dir"):
        for dirpath, _, files in os.walk(os.path.join(build, "magcal", "CMakeFiles", lib_dir)):
            ci += [os.path.join(dirpath, f) for f in files if f.endswith(".ci")]
    frames, edges, names, by_name = parse_ci(ci)
    depth, path, ext, dyn = worst_stack(frames, edges, names, by_name, "magcal_step")
    row["stack"] = depth
    row["stack_dynamic"] = dyn
    row["stack_path"] = " > ".join(path)
    row["stack_external"] = " ".join(sorted(x for x in ext if not x.startswith("__builtin")))

    if tc is None:
        return row
    fw = os.path.join(build, "cross")
    e_t = size_of(tool, [os.path.join(fw, "magcal_fw_empty")])[0]
    row["linked_filter"] = size_of(tool, [os.path.join(fw, "magcal_fw_min")])[0] - e_t
    row["linked_init_step"] = size_of(tool, [os.path.join(fw, "magcal_fw_init_step")])[0] - e_t
    if os.path.exists(os.path.join(fw, "magcal_fw_min_igrf")):
        row["linked_filter_igrf"] = size_of(tool, [os.path.join(fw, "magcal_fw_min_igrf")])[0] - e_t

    chk = os.path.join(ROOT, "cross", "check-image.sh")
    images = [os.path.join(fw, "magcal_fw_min"), lib]
    if os.path.exists(igrf):
        images += [os.path.join(fw, "magcal_fw_min_igrf"), igrf]
    checks = []
    ok = True
    r = run(["sh", chk, "no-heap-printf", tool + "nm"] + images, check=False)
    checks.append("heap/printf " + ("ok" if r.returncode == 0 else "FAIL"))
    ok &= r.returncode == 0
    if fpu == "none":
        r = run(["sh", chk, "no-fpu", tool + "objdump", arch] + images, check=False)
        checks.append("no-FPU " + ("ok" if r.returncode == 0 else "FAIL"))
        ok &= r.returncode == 0
    if fpu == "sp" and scalar == "float":
        r = run(["sh", chk, "no-double", tool + "nm"] + images, check=False)
        checks.append("no-double " + ("ok" if r.returncode == 0 else "FAIL"))
        ok &= r.returncode == 0
    row["checks"] = ", ".join(checks)
    row["checks_ok"] = ok

    step = os.path.join(fw, "magcal_fw_step")
    syms = run([tool + "nm", step]).stdout
    begin = int(re.search(r"^([0-9a-f]+) T cross_mark_begin$", syms, re.M).group(1), 16) & ~1
    end = int(re.search(r"^([0-9a-f]+) T cross_mark_end$", syms, re.M).group(1), 16) & ~1
    counts = os.path.join(build, "insn_counts.txt")
    cmd = qemu + QEMU_COMMON + ["-d", "plugin", "-plugin",
                                "%s,start=0x%x,stop=0x%x,out=%s" % (plugin, begin, end, counts),
                                "-kernel", step]
    rc, out = qemu_run(cmd)
    row["fw_step_status"] = rc
    m = re.search(r"stack used by magcal_step \(bytes\) (\d+)", out)
    row["stack_measured"] = int(m.group(1)) if m else None
    vals = [int(x) for x in open(counts).read().split()]
    overhead, steps = vals[0], vals[1:]
    row["insn_mean"] = int(round(sum(steps) / float(len(steps)))) - overhead
    row["insn_max"] = max(steps) - overhead
    row["insn_steps"] = len(steps)
    # Deterministic: a second run must give the same counts.
    if args.repeat:
        qemu_run(cmd)
        again = [int(x) for x in open(counts).read().split()]
        row["insn_repeatable"] = again == vals
    return row


def measure_q31(name, model, args, plugin):
    """Fixed-point rows (library magcal_q31, images magcal_fw_q31_min and
    magcal_fw_q31_step of cross/CMakeLists.txt), from the build tree that
    measure() made for the same target and model; model 18 only. None if the
    tree has no fixed-point library."""
    tc, scalar, qemu, fpu, arch = TARGETS[name]
    tool = TOOLS[arch]
    build = os.path.join(args.out, "%s-m%d%s" % (name, model, args.opt.replace("-", "_") if args.opt else ""))
    lib = os.path.join(build, "magcal", "libmagcal_q31.a")
    fw = os.path.join(build, "cross")
    step = os.path.join(fw, "magcal_fw_q31_step")
    if tc is None or model != 18 or not os.path.exists(lib) or not os.path.exists(step):
        return None
    row = {"target": name, "scalar": "q31", "model": model}
    row["code_filter"] = sum(member_sizes(tool, lib).values())
    t, d, b = size_of(tool, [lib])
    row["static_filter"] = d + b
    e_t = size_of(tool, [os.path.join(fw, "magcal_fw_empty")])[0]
    row["linked_filter"] = size_of(tool, [os.path.join(fw, "magcal_fw_q31_min")])[0] - e_t
    ci = []
    for lib_dir in ("magcal_q31.dir", "magcal_core.dir", "magcal_version_obj.dir"):
        for dirpath, _, files in os.walk(os.path.join(build, "magcal", "CMakeFiles", lib_dir)):
            ci += [os.path.join(dirpath, f) for f in files if f.endswith(".ci")]
    frames, edges, names, by_name = parse_ci(ci)
    depth, path, ext, dyn = worst_stack(frames, edges, names, by_name, "magcal_q31_step")
    row["stack"] = depth
    row["stack_dynamic"] = dyn
    row["stack_path"] = " > ".join(path)
    row["stack_external"] = " ".join(sorted(x for x in ext if not x.startswith("__builtin")))
    images = [os.path.join(fw, "magcal_fw_q31_min"), lib]
    r = run(["sh", os.path.join(ROOT, "test", "q31", "check_no_float.sh"), tool + "nm"] + images, check=False)
    ok = r.returncode == 0
    checks = ["no-float " + ("ok" if ok else "FAIL")]
    r = run(["sh", os.path.join(ROOT, "cross", "check-image.sh"), "no-heap-printf", tool + "nm"] + images, check=False)
    checks.append("heap/printf " + ("ok" if r.returncode == 0 else "FAIL"))
    ok &= r.returncode == 0
    row["checks"] = ", ".join(checks)
    row["checks_ok"] = ok
    syms = run([tool + "nm", step]).stdout
    begin = int(re.search(r"^([0-9a-f]+) T cross_mark_begin$", syms, re.M).group(1), 16) & ~1
    end = int(re.search(r"^([0-9a-f]+) T cross_mark_end$", syms, re.M).group(1), 16) & ~1
    counts = os.path.join(build, "insn_counts_q31.txt")
    rc, out = qemu_run(qemu + QEMU_COMMON + ["-d", "plugin", "-plugin",
                                             "%s,start=0x%x,stop=0x%x,out=%s" % (plugin, begin, end, counts),
                                             "-kernel", step])
    row["fw_step_status"] = rc
    m = re.search(r"sizeof\(magcal_q31_filter_t\) (\d+)", out)
    row["state"] = int(m.group(1)) if m else None
    m = re.search(r"stack used by magcal_q31_step \(bytes\) (\d+)", out)
    row["stack_measured"] = int(m.group(1)) if m else None
    vals = [int(x) for x in open(counts).read().split()]
    overhead, steps = vals[0], vals[1:]
    row["insn_mean"] = int(round(sum(steps) / float(len(steps)))) - overhead
    row["insn_max"] = max(steps) - overhead
    row["insn_steps"] = len(steps)
    return row


def fmt(v):
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return "{:,}".format(v)
    return str(v)


def model_label(r):
    """The model column: "18", or "18 + 6" with term states compiled in and enabled."""
    label = str(r["model"]) + (" + %d" % r["terms"] if r.get("terms") else "")
    return label + {1: " misalign, vector steps", 2: " misalign, magnitude steps"}.get(r.get("vector", 0), "")


def markdown(rows):
    head = ["target", "scalar", "model", "code filter", "code IGRF", "code batch", "linked init+step", "linked filter",
            "linked filter+IGRF", "static RAM", "sizeof(magcal_filter_t)", "stack (static)",
            "stack (measured)", "insn/step mean", "insn/step max", "checks"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        static = r.get("static_filter_igrf", r.get("static_filter"))
        stack = fmt(r.get("stack")) + (" (dyn)" if r.get("stack_dynamic") else "")
        lines.append("| " + " | ".join([
            r["target"], r["scalar"], model_label(r), fmt(r.get("code_filter")),
            fmt(r.get("code_igrf")), fmt(r.get("code_batch")), fmt(r.get("linked_init_step")),
            fmt(r.get("linked_filter")),
            fmt(r.get("linked_filter_igrf")),
            fmt(static), fmt(r.get("state")), stack, fmt(r.get("stack_measured")),
            fmt(r.get("insn_mean")), fmt(r.get("insn_max")), r.get("checks", "n/a")]) + " |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="/tmp/build-footprint")
    ap.add_argument("--models", type=int, nargs="+", default=[9, 12, 18])
    ap.add_argument("--targets", nargs="+", default=DEFAULT_TARGETS, choices=list(TARGETS))
    ap.add_argument("--terms", type=int, nargs="+", default=[0], choices=[0, 3, 6, 9, 12],
                    help="term states compiled in and enabled by the step driver (MAGCAL_MAX_TERMS, issue 14; "
                         "float filter only, the q31 rows are measured with 0)")
    ap.add_argument("--vector", type=int, default=0, choices=[0, 1, 2],
                    help="issue 15, with --terms 3: 1 the step driver enables MAGCAL_TERM_MISALIGN and makes every "
                         "step a vector update (magcal_step_att), 2 the same states with magnitude steps")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--opt", help="optimisation flag instead of the toolchain's Release default, e.g. -Os")
    ap.add_argument("--repeat", action="store_true", help="run each count twice and compare")
    ap.add_argument("--markdown", help="also write the table to this file")
    ap.add_argument("--csv", help="also write every measured value to this CSV file")
    args = ap.parse_args()
    args.out = os.path.abspath(args.out)
    os.makedirs(args.out, exist_ok=True)

    plugin = None
    if any(TARGETS[t][0] for t in args.targets):
        plugin = run(["sh", os.path.join(ROOT, "cross", "plugin", "build.sh"),
                      os.path.join(args.out, "plugin"), os.path.join(args.out, "deps")]).stdout.strip().splitlines()[-1]
    rows, failed = [], []
    for t in args.targets:
        for m in args.models:
            for nt in args.terms:
                sys.stderr.write("footprint: %s model %d terms %d\n" % (t, m, nt))
                try:
                    rows.append(measure(t, m, args, plugin, nt))
                    q = measure_q31(t, m, args, plugin) if nt == 0 else None
                    if q is not None:
                        rows.append(q)
                except (RuntimeError, subprocess.TimeoutExpired, OSError, AttributeError) as e:
                    failed.append("%s model %d terms %d: %s" % (t, m, nt, e))
    table = markdown(rows)
    print(table)
    print()
    for r in rows:
        print("%s %s model %s: worst stack path %s; external calls (frames not counted): %s%s" % (
            r["target"], r["scalar"], model_label(r), r.get("stack_path"), r.get("stack_external") or "none",
            "" if r.get("fw_step_status", 0) == 0 else "; fw_step exit status %s" % r.get("fw_step_status")))
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(table + "\n")
    if args.csv:
        keys = sorted({k for r in rows for k in r})
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            for r in rows:
                w.writerow(r)
    bad = [r for r in rows if r.get("checks_ok") is False or r.get("fw_step_status", 0) != 0]
    for f in failed:
        print("FAILED: " + f)
    for r in bad:
        print("CHECK FAILED: %s model %d: %s, fw_step status %s" % (
            r["target"], r["model"], r.get("checks"), r.get("fw_step_status")))
    return 1 if failed or bad else 0


if __name__ == "__main__":
    sys.exit(main())

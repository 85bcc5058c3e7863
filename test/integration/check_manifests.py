#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""The Zephyr module (zephyr/) and the PlatformIO manifest (library.json)
compile what the CMake build compiles, with its flags, and the result runs.

Neither Zephyr's SDK nor PlatformIO is installed in CI, so this test does
what each would do with the manifest, with our arm-none-eabi toolchain:
  - library.json: its version is project(VERSION); its srcDir/srcFilter
    select exactly the CMake build's flight sources; its headers exist; its
    flags (-I paths, -std, -ffp-contract) compile them for Cortex-M4F
    (toolchains/cortex-m4f.cmake's CPU flags) with -Werror; the firmware
    example links against them and passes on QEMU mps2-an386.
  - zephyr/: module.yml names existing build files; every CONFIG_ the glue
    reads is defined in zephyr/Kconfig; the glue, run by a stand-in for
    Zephyr's CMake functions (zephyr_shim/) with the Kconfig defaults and
    with CONFIG_MAGCAL_MAX_STATES=12, builds exactly the CMake flight sources
    for Cortex-M0+ (toolchains/cortex-m0plus.cmake) and the firmware example
    passes on QEMU microbit.
Not run: a real `west build` or `pio run`.
Usage: check_manifests.py SRC CMAKE_SOURCES_FILE WORK VERSION
"""
import glob
import json
import os
import re
import shlex
import shutil
import subprocess
import sys

SRC, CMAKE_LIST, WORK, VERSION = sys.argv[1:5]
FW = os.path.join(SRC, "test", "integration", "firmware")
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def run(cmd, **kw):
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)
    if p.returncode != 0:
        print(" ".join(cmd) + "\n" + p.stdout)
        raise SystemExit("command failed")
    return p.stdout


def qemu(machine, elf):
    return run(["qemu-system-arm", "-M", machine, "-nographic", "-monitor", "none", "-serial", "none",
                "-semihosting-config", "enable=on,target=native", "-kernel", elf])


def cpu_flags(toolchain):
    text = open(os.path.join(SRC, "toolchains", toolchain)).read()
    return shlex.split(re.search(r'MAGCAL_CROSS_CPU_FLAGS "([^"]+)"', text).group(1))


cmake_sources = sorted(os.path.realpath(l.strip()) for l in open(CMAKE_LIST) if l.strip())
check(len(cmake_sources) > 0, "the CMake build lists its flight sources (%d)" % len(cmake_sources))
shutil.rmtree(WORK, ignore_errors=True)
os.makedirs(WORK)

# --- PlatformIO ---------------------------------------------------------------
lib = json.load(open(os.path.join(SRC, "library.json")))
b = lib["build"]
check(lib["version"] == VERSION, "library.json version %s == project(VERSION) %s" % (lib["version"], VERSION))
check(lib.get("license") == "Apache-2.0", "library.json licence Apache-2.0")
src_dir = os.path.join(SRC, b["srcDir"])
inc_dir = os.path.join(SRC, b["includeDir"])
selected = []
for pat in b["srcFilter"]:
    m = re.fullmatch(r"\+<(.+)>", pat)
    check(m is not None, "srcFilter entry %s is an inclusion" % pat)
    selected += glob.glob(os.path.join(src_dir, m.group(1)))
selected = sorted(os.path.realpath(f) for f in selected)
check(selected == cmake_sources, "library.json selects the CMake flight sources")
for h in lib["headers"]:
    check(os.path.isfile(os.path.join(inc_dir, h)), "library.json header %s exists" % h)
flags = []
for f in b["flags"]:
    parts = shlex.split(f)
    if parts[0] == "-I":
        path = os.path.join(SRC, parts[1])
        check(os.path.isdir(path), "library.json include %s exists" % parts[1])
        flags.append("-I" + path)
    else:
        flags += parts
for e in lib["export"]["include"]:
    check(os.path.exists(os.path.join(SRC, e)), "library.json exports %s, which exists" % e)
m4 = cpu_flags("cortex-m4f.cmake")
objs = []
for s in selected:
    o = os.path.join(WORK, "pio_" + os.path.basename(s) + ".o")
    run(["arm-none-eabi-gcc"] + m4 + ["-O2", "-Wall", "-Wextra", "-Wdouble-promotion", "-Werror", "-I" + inc_dir]
        + flags + ["-c", s, "-o", o])
    objs.append(o)
run(["arm-none-eabi-ar", "rcs", os.path.join(WORK, "libpio_magcal.a")] + objs)
elf = os.path.join(WORK, "pio_firmware.elf")
run(["arm-none-eabi-gcc"] + m4 + ["-O2", "-I" + inc_dir] + flags
    + [os.path.join(FW, f) for f in ("main.c", "app.c", "board.c")]
    + [os.path.join(WORK, "libpio_magcal.a"), "-lm", "-nostartfiles", "--specs=nano.specs", "--specs=nosys.specs",
       "-L" + FW, "-Tmps2.ld", "-Wl,--gc-sections", "-o", elf])
out = qemu("mps2-an386", elf)
print(out.strip())
check("firmware: PASS" in out, "PlatformIO-style build for Cortex-M4F runs the firmware example on QEMU")

# --- Zephyr -------------------------------------------------------------------
# module.yml is YAML; its three keys are read without a YAML library.
ytext = open(os.path.join(SRC, "zephyr", "module.yml")).read()
name = re.search(r"^name:\s*(\S+)", ytext, re.M)
ycmake = re.search(r"^build:\n(?:\s+.*\n)*?\s+cmake:\s*(\S+)", ytext, re.M)
ykconfig = re.search(r"^build:\n(?:\s+.*\n)*?\s+kconfig:\s*(\S+)", ytext, re.M)
check(name is not None and name.group(1) == "magcal", "module.yml name magcal")
check(ycmake is not None and ykconfig is not None, "module.yml has build.cmake and build.kconfig")
glue = os.path.join(SRC, ycmake.group(1), "CMakeLists.txt")
kconfig = os.path.join(SRC, ykconfig.group(1))
check(os.path.isfile(glue) and os.path.isfile(kconfig), "module.yml names existing CMake and Kconfig files")
ktext = open(kconfig).read()
defined = set(re.findall(r"^config (\w+)", ktext, re.M))
used = set(re.findall(r"CONFIG_(\w+)", open(glue).read()))
check(used <= defined, "every CONFIG_ of the glue is in Kconfig (%s)" % ", ".join(sorted(used - defined) or ["all"]))
defaults = {"MAGCAL": "y"}
for name, body in re.findall(r"^config (\w+)\n((?:\t.*\n|\n)*)", ktext, re.M):
    d = re.search(r"^\tdefault (\S+)", body, re.M)
    if d:
        defaults[name] = d.group(1)
    elif re.search(r"^\tbool", body, re.M) and name not in defaults:
        defaults[name] = ""
for label, over in (("defaults", {}), ("12 states", {"MAGCAL_MAX_STATES": "12"})):
    conf = dict(defaults, **over)
    bdir = os.path.join(WORK, "zephyr_" + label.replace(" ", "_"))
    run(["cmake", "-S", os.path.join(SRC, "test", "integration", "zephyr_shim"), "-B", bdir,
         "-DCMAKE_TOOLCHAIN_FILE=" + os.path.join(SRC, "toolchains", "cortex-m0plus.cmake"),
         "-DCMAKE_BUILD_TYPE=Release", "-DMAGCAL_DIR=" + SRC, "-DBOARD_LDSCRIPT=microbit.ld"]
        + ["-DCONFIG_%s=%s" % kv for kv in conf.items()])
    run(["cmake", "--build", bdir, "-j2"])
    srcs = sorted(os.path.realpath(l.strip()) for l in open(os.path.join(bdir, "module_sources.txt")) if l.strip())
    check(srcs == cmake_sources, "Zephyr glue (%s) compiles the CMake flight sources" % label)
    hdr = open(os.path.join(bdir, "modules", "magcal", "generated", "magcal", "magcal_config.h")).read()
    check("#define MAGCAL_MAX_STATES %s" % conf["MAGCAL_MAX_STATES"] in hdr and
          '#define MAGCAL_VERSION_STRING "%s"' % VERSION in hdr,
          "Zephyr glue (%s) header: MAGCAL_MAX_STATES %s, version %s" % (label, conf["MAGCAL_MAX_STATES"], VERSION))
    out = qemu("microbit", os.path.join(bdir, "firmware.elf"))
    print(out.strip())
    check("firmware: PASS" in out, "Zephyr glue (%s) for Cortex-M0+ runs the firmware example on QEMU" % label)

if failures:
    raise SystemExit("%d check(s) failed" % len(failures))
print("manifests: all checks passed")

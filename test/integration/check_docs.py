#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""The code in the documentation is code that builds:
  - the complete firmware example of docs/integration.md is, verbatim,
    test/integration/firmware/app.c (which the other tests build and run);
  - the README's "The API in a short example" compiles (-Wall -Wextra
    -Werror, C99) against the headers of a default build.
Usage: check_docs.py SRC GENERATED_F32_DIR CC WORK
"""
import os
import re
import subprocess
import sys

SRC, GEN, CC, WORK = sys.argv[1:5]
os.makedirs(WORK, exist_ok=True)


def section_code(path, heading):
    text = open(path).read()
    start = text.index(heading)
    nxt = re.search(r"^## ", text[start + len(heading):], re.M)
    body = text[start:start + len(heading) + (nxt.start() if nxt else len(text))]
    blocks = re.findall(r"```c\n(.*?)```", body, re.S)
    if not blocks:
        raise SystemExit("no C block under %s in %s" % (heading, path))
    return blocks[-1]


doc = section_code(os.path.join(SRC, "docs", "integration.md"), "## A complete firmware example")
app = open(os.path.join(SRC, "test", "integration", "firmware", "app.c")).read()
if doc != app:
    raise SystemExit("docs/integration.md's firmware example is not test/integration/firmware/app.c")
print("ok   docs/integration.md example == test/integration/firmware/app.c")

readme = section_code(os.path.join(SRC, "README.md"), "## The API in a short example")
src = os.path.join(WORK, "readme_example.c")
open(src, "w").write(readme)
p = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror",
                    "-I" + os.path.join(SRC, "include"), "-I" + GEN,
                    "-c", src, "-o", os.path.join(WORK, "readme_example.o")],
                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
if p.returncode != 0:
    raise SystemExit("the README example does not compile:\n" + p.stdout)
print("ok   the README example compiles")

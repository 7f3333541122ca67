"""Summarise a py-spy raw profile (``py-spy record --native -f raw``) of the closed loop:
the share of samples inside the loop (``simulate`` or ``simulate_baseline``) by where the
leaf frame runs (numpy, Pinocchio, LAPACK/BLAS, the Python interpreter, ...) and the top
Python functions by inclusive share.

    py-spy record -r 1000 --native -f raw -o p.txt -- python benchmarks/spy_target.py [--baseline]
    python benchmarks/spy_summary.py p.txt
"""

from __future__ import annotations

import re
import sys
from collections import Counter

LOOP = ("simulate (", "simulate_baseline (")
#: (category, substrings of a native frame's library)
LIBS = (("numpy", ("_multiarray_umath", "numpy", "_umath")),
        ("pinocchio", ("pinocchio", "libpinocchio", "boost_python", "libboost")),
        ("lapack/blas", ("openblas", "lapack", "scipy_openblas", "_flapack", "libgfortran")),
        ("python interpreter", ("libpython", "python3", "(python", "ld-linux")),
        ("libc/libm", ("libc.so", "libm.so")))


def _category(frame: str) -> str:
    lib = re.search(r"\(([^)]*)\)$", frame)
    name = lib.group(1) if lib else frame
    if ".py:" in name or ".py" in frame.split(" (")[-1]:
        return "python interpreter"
    for cat, keys in LIBS:
        if any(k in name for k in keys):
            return cat
    return "other native"


def summarise(path: str, top: int = 25) -> str:
    cats: Counter[str] = Counter()
    incl: Counter[str] = Counter()
    total = 0
    with open(path) as fh:
        for line in fh:
            stack, _, count = line.rstrip("\n").rpartition(" ")
            frames = stack.split(";")
            idx = next((i for i, f in enumerate(frames) if f.startswith(LOOP)), None)
            if idx is None:
                continue
            n = int(count)
            total += n
            cats[_category(frames[-1])] += n
            seen = set()
            for f in frames[idx:]:
                if ".py:" in f:
                    name = f.split(" (")[0] + " (" + f.split(" (")[1].split(":")[0] + ")"
                    if name not in seen:
                        seen.add(name)
                        incl[name] += n
    lines = [f"samples in the loop: {total}", "leaf frame by library:"]
    lines += [f"  {c:20s} {100 * n / total:5.1f}%" for c, n in cats.most_common()]
    lines.append("python functions, inclusive:")
    lines += [f"  {100 * n / total:5.1f}%  {f}" for f, n in incl.most_common(top)]
    return "\n".join(lines)


if __name__ == "__main__":
    print(summarise(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 25))

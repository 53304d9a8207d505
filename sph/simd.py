"""`python -m sph.simd`: what the compiler made of the two pair loops (design §9, `make bench`).

It compiles `rates.momentum_rate` and `rates.continuity_and_heating_rates` on a small list
and counts, in the machine code Numba generated, the packed double-precision instructions
(several values at once, on xmm/ymm/zmm registers) against the scalar ones. The pair terms
hold over 20 multiplications per pair, the kernels' other loops under 10 between them (the
scalar pair loop of an earlier version compiled to 9 and 3 packed multiplies, the vectorised
one to 45-63): so a pass whose code holds fewer than PAIR_MULTIPLIES packed multiplies has a
scalar pair loop. A function loaded from Numba's cache has no machine code to inspect, so
the counting runs in a child process with an empty cache of its own.

`--kept` prints the counts kept from an earlier count of the same code: the key is the
source of every file of sph/ (this one and the kernels' included), the Numba and LLVM versions and the host CPU, so a change
to any of them counts again (`jetbench compile` counts once when the venv is built; the
test suite then reads the count).
"""
from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from . import rates
from .pair_terms import PairScheme

PACKED = ("vgatherqpd", "vgatherdpd", "vdivpd", "vsqrtpd", "vmulpd", "vaddpd", "vsubpd", "divpd", "sqrtpd", "mulpd")
PAIR_MULTIPLIES = 20
SCALAR = ("vdivsd", "vsqrtsd", "vmulsd", "vaddsd", "vsubsd", "divsd", "sqrtsd", "mulsd")


def instruction_counts(asm: str) -> tuple[dict, str]:
    """Counts of the PACKED and SCALAR mnemonics, and the widest register seen."""
    counts = {op: len(re.findall(rf"^\s+{op}\s", asm, flags=re.M)) for op in PACKED + SCALAR}
    widest = "zmm" if "%zmm" in asm else "ymm" if "%ymm" in asm else "xmm"
    return counts, widest


def _half_list(x, h):
    """The half neighbour list (partners J > I within h_I + h_J, CSR) of a few points, by
    brute force: so that only the two passes compile in the child, not the cell search."""
    n = len(x)
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2))
    partners = [np.flatnonzero((d[i] < h[i] + h) & (np.arange(n) > i)) for i in range(n)]
    start = np.concatenate(([0], np.cumsum([len(p) for p in partners]))).astype(np.int64)
    return start, np.concatenate(partners).astype(np.int64)


FRESH_CACHE = "SPH_SIMD_FRESH_CACHE"   # set in the child that compiles into an empty cache


def kept_counts_path() -> Path:
    """Where the counts of this code on this host are kept (beside the Numba cache)."""
    import llvmlite
    import llvmlite.binding as llvm
    import numba

    from impact.kernel_cache import source_key

    key = hashlib.sha256(source_key([Path(__file__).resolve().parent]).encode())   # every file of sph/
    key.update(f"{numba.__version__} {llvmlite.__version__} {llvm.get_host_cpu_name()} "
               f"{llvm.get_host_cpu_features().flatten()}".encode())
    return Path(__file__).resolve().parent / "__pycache__" / f"simd-{key.hexdigest()[:20]}.txt"


def count_in_child() -> tuple[int, str]:
    """Compile and count in a child with an empty cache; (exit code, its output)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, **{FRESH_CACHE: "1"})
        proc = subprocess.run([sys.executable, "-m", "sph.simd"], env=env, capture_output=True, text=True)
    sys.stderr.write(proc.stderr)
    return proc.returncode, proc.stdout


def main():
    if os.environ.get(FRESH_CACHE) != "1":
        kept = kept_counts_path() if "--kept" in sys.argv[1:] else None
        if kept is not None and kept.exists():
            print(kept.read_text(), end="")
            return
        code, out = count_in_child()
        print(out, end="")
        if kept is not None and code == 0:
            kept.parent.mkdir(exist_ok=True)
            partial = kept.with_suffix(f".{os.getpid()}.partial")
            partial.write_text(out)
            os.replace(partial, kept)      # whole or absent, when two processes count at once
        sys.exit(code)
    rng = np.random.default_rng(0)
    n = 64
    x = rng.random((n, 3))
    v = rng.random((n, 3))
    ones = np.ones(n)
    h = np.full(n, 0.3)
    start, index = _half_list(x, h)
    # The default scheme with a physical viscosity and Balsara's curl: every term of the row loops.
    scheme = PairScheme(viscosity=0.1, want_curl=True)
    rates.momentum_rate(x, v, ones, ones, ones, ones, h, ones, ones, n, start, index, scheme)
    rates.continuity_and_heating_rates(x, v, ones, ones, ones, ones, h, ones, ones, n, start, index, scheme,
                                       rates.NO_GRADIENT)
    for kernel in (rates.momentum_rate, rates.continuity_and_heating_rates):
        asm = "\n".join(kernel.inspect_asm().values())
        counts, widest = instruction_counts(asm)
        packed = {op: k for op, k in counts.items() if op in PACKED and k}
        scalar = sum(k for op, k in counts.items() if op in SCALAR)
        vectorised = counts["vmulpd"] + counts["mulpd"] >= PAIR_MULTIPLIES
        print(f"simd {kernel.__name__}: pair loop {'vectorised' if vectorised else 'SCALAR'} "
              f"(widest register {widest}); packed {packed}; scalar arithmetic {scalar}")


if __name__ == "__main__":
    main()

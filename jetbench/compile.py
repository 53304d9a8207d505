"""`jetbench compile`: fill the Numba cache with every solver's kernels once, on short runs of
the paper case, so neither a user's first run nor the test suite pays for the compilation
(about 30 s for the 3D SPH, 15 s each for the r–z SPH and the FEM, on one core each).

The runs are the solvers' own commands in child processes, `jobs` at a time (Numba compiles
on one thread, so two cores compile two solvers at once); their records go to a scratch
directory that is removed. Kernels a run does not reach (another kernel form, the remesh)
compile where they are first used, as without this step. The last job counts the packed
instructions in the SPH pair loops (`python -m sph.simd --kept`, about 20 s), kept for the
test that checks them.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

from impact.case import bundled_cases
from impact.solvers import SOLVERS

# (solver, options): each run short, together reaching every kernel of the solvers' paths.
WARM_RUNS = (("sph", ("--t-end", "0.02")),
             ("sph", ("--t-end", "0.02", "--set", "sph.geometry=axisymmetric")),
             ("fem", ("--t-end", "0.02")),
             # ALE: a rezone and remap at the first check (a Δt trigger that fires at once).
             ("fem", ("--t-end", "0.1", "--set", "fem.mode=ale", "--set", "fem.ale_dt_ratio=0.9999",
                      "--set", "fem.ale_check_every=2")))
# Not a run: the count of packed instructions in the SPH pair loops, which compiles them
# afresh; it is kept (sph/simd.py, --kept) for the test that reads it.
SIMD_COUNT = ("-m", "sph.simd", "--kept")


def _run(cmd, what):
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, *cmd], capture_output=True, text=True)
    return proc.returncode, time.perf_counter() - start, what, proc.stderr[-500:]


def compile_kernels(jobs: int = 2) -> int:
    """Run WARM_RUNS and SIMD_COUNT, `jobs` at a time; print each one's seconds; 1 if any failed."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="jetbench-compile-") as tmp:
        commands = [(("-m", SOLVERS[solver].package, "run", str(bundled_cases()["paper"]), "--out", f"{tmp}/{k}",
                      "--quiet", *options), f"{solver} {' '.join(options)}")
                    for k, (solver, options) in enumerate(WARM_RUNS)] + [(SIMD_COUNT, "sph.simd --kept")]
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            results = list(pool.map(lambda c: _run(*c), commands))
    failed = 0
    for code, seconds, what, err in results:
        print(f"  {seconds:5.1f} s  {what}")
        if code != 0:
            failed += 1
            print(f"    failed (exit {code}): {err.strip()}", file=sys.stderr)
    print(f"compiled the solvers' kernels in {time.perf_counter() - start:.1f} s ({jobs} at a time)")
    return 1 if failed else 0

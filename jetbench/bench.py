"""`python -m jetbench.bench [--only sph|reference_fem] [--late]` (make bench, make bench-late): the
speed table of design §9.

Each measurement runs a solver's command in a fresh process and reads its run record, so
the bench sees exactly what a user runs; peak memory is the child's maximum resident set.
"Cold" runs with an empty Numba cache (JIT compilation included), "warm" with the cache
the cold run filled. The table is printed and written to reports/bench/bench.json (with
`--only`, one solver's runs, to bench-SOLVER.json; with `--late`, which adds the r–z late levels
to 90 µs, -late before .json). For the SPH, it also prints what the
compiler made of the pair loops (`sph.simd`: packed or scalar arithmetic).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from impact.reading import read_summary

ROOT = Path(__file__).resolve().parent.parent
CASE = ROOT / "cases" / "paper.toml"
# (label, command module, extra arguments, simulated µs): short runs where the full one is long.
SPH_RUNS = [("sph res 1", ["--resolution", "1", "--t-end", "10"]),
            ("sph res 2", ["--resolution", "2", "--t-end", "2"]),
            ("sph res 4", ["--resolution", "4", "--t-end", "0.5"]),
            ("sph paper 90us", ["--resolution", "1"]),
            # The r–z SPH (design §4.8): resolution 16 to 10.95 µs (22,016 particles), and at
            # resolution 4 (1408 particles) beside the 3D paper layout's 1472.
            ("sph r-z res 4", ["--resolution", "4", "--t-end", "10.95", "--set", "sph.geometry=axisymmetric",
                               "--set", "sph.layout=paper"]),
            ("sph r-z res 16", ["--resolution", "16", "--t-end", "10.95", "--set", "sph.geometry=axisymmetric",
                                "--set", "sph.layout=paper"])]
# With --late: the r–z SPH's late levels to 90 µs (design §6 "The late flow", §9), which take
# minutes to hours on 2 cores: resolutions 8 (5,504 particles), 16 (22,016) and 32 (88,064).
RZ = ["--set", "sph.geometry=axisymmetric", "--set", "sph.layout=paper"]
LATE_SPH_RUNS = [(f"sph r-z res {k} 90us", ["--resolution", str(k), *RZ]) for k in (8, 16, 32)]
LATE_LIMITS_S = {16: 300.0, 32: 1800.0}      # design §9's targets for the late levels, wall s on 2 cores
# The Lagrangian FEM runs go to fem.t_end or, as they do, to their first inverted element;
# the ALE run to 90 µs.
FEM_RUNS = [("fem 0.01 cm", []),
            ("fem 0.005 cm", ["--set", "fem.element_size=0.005"]),
            ("fem 0.0025 cm", ["--set", "fem.element_size=0.0025"]),
            ("fem ale 0.01 cm 90us", ["--set", "fem.mode=ale"])]


def _run(module, args, out, cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", module, "run", str(CASE), "--out", str(out), "--quiet", *args],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{module} {' '.join(args)} failed: {proc.stderr.read().decode()[-500:]}")
    return wall, usage.ru_maxrss * 1024, read_summary(out)


def _simd_report():
    """What `python -m sph.simd` says of the pair loops (it compiles them afresh)."""
    proc = subprocess.run([sys.executable, "-m", "sph.simd"], cwd=ROOT, capture_output=True, text=True)
    return proc.stdout.strip() if proc.returncode == 0 else f"sph.simd failed: {proc.stderr.strip()[-300:]}"


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m jetbench.bench")
    parser.add_argument("--only", choices=("sph", "reference_fem"), help="one solver's runs")
    parser.add_argument("--late", action="store_true",
                        help="add the r-z SPH's late levels to 90 us (resolutions 8, 16, 32: hours on 2 cores)")
    options = parser.parse_args(argv)
    rows = []
    simd = None
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for module, runs in (("sph", SPH_RUNS + (LATE_SPH_RUNS if options.late else [])), ("reference_fem", FEM_RUNS)):
            if options.only and module != options.only:
                continue
            cache = tmp / f"cache-{module}"
            cache.mkdir()
            if module == "sph":
                simd = _simd_report()
            compiled = set()
            for k, (label, args) in enumerate(runs):
                cold = None
                # The first run of each solver compiles into the empty cache (its cold time); so
                # does the first of each other kernel set (the r–z SPH, the ALE), untimed, so
                # that every warm row runs on compiled kernels.
                kernels = tuple(a for a in args if a.startswith(("sph.geometry=", "fem.mode=")))
                if kernels not in compiled:
                    if k == 0:
                        cold, _, _ = _run(module, args, tmp / f"cold-{k}-{module}", cache)
                    else:       # a few steps compile them (the last --t-end is the one read)
                        _run(module, [*args, "--t-end", "0.05"], tmp / f"cold-{k}-{module}", cache)
                    compiled.add(kernels)
                wall, rss, s = _run(module, args, tmp / f"warm-{k}-{module}", cache)
                row = {"run": label, "steps": s["steps"], "wall_s": s["wall_s"], "process_s": wall,
                       "cold_process_s": cold, "peak_rss_mb": rss / 2**20, "t_reached_us": s["t_reached"]}
                if module == "sph":
                    n = s["n_particles"]
                    row.update(particles=n, neighbours=s["mean_neighbours"],
                               particle_steps_per_s=s["particle_steps_per_s"],
                               pairs_per_s=s["particle_steps_per_s"] * s["mean_neighbours"])
                else:
                    row.update(elements=s["n_elements"], element_steps_per_s=s["element_steps_per_s"])
                rows.append(row)
    # (3D runs only: an r–z particle's bytes differ.)
    sph = [r for r in rows if "particles" in r and r["run"] != "sph paper 90us" and "r-z" not in r["run"]]
    if len(sph) >= 2:
        # Memory per particle from the growth of peak RSS between the smallest and largest run.
        a, b = sph[0], sph[-1]
        per_particle = (b["peak_rss_mb"] - a["peak_rss_mb"]) * 2**20 / (b["particles"] - a["particles"])
    else:
        per_particle = None
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    print(f"machine: {machine}")
    print(f"{'run':<16}{'size':>9}{'steps':>7}{'nbrs':>6}{'rate/s':>10}{'pairs/s':>10}{'wall s':>8}{'cold s':>8}{'RSS MB':>8}")
    for r in rows:
        size = r.get("particles", r.get("elements"))
        rate = r.get("particle_steps_per_s", r.get("element_steps_per_s"))
        nb = f"{r['neighbours']:.0f}" if "neighbours" in r else "-"
        pairs = f"{r['pairs_per_s']:.3g}" if "pairs_per_s" in r else "-"
        cold = f"{r['cold_process_s']:.1f}" if r["cold_process_s"] else "-"
        print(f"{r['run']:<16}{size:>9}{r['steps']:>7}{nb:>6}{rate:>10.3g}{pairs:>10}{r['wall_s']:>8.2f}{cold:>8}{r['peak_rss_mb']:>8.0f}")
    if simd:
        print(simd)
    if per_particle is not None:
        print(f"memory per particle (RSS growth {sph[0]['run']} → {sph[-1]['run']}): {per_particle:.0f} bytes")
    targets = _targets(rows, per_particle)
    for name, value, limit, met in targets:
        print(f"target {name}: {value:.3g} (limit {limit:g}) {'met' if met else 'NOT met'}")
    out = ROOT / "reports" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    name = (f"bench-{options.only}" if options.only else "bench") + ("-late" if options.late else "") + ".json"
    (out / name).write_text(json.dumps({"machine": machine, "runs": rows, "simd": simd,
                                                "bytes_per_particle": per_particle,
                                                "targets": [dict(zip(("target", "value", "limit", "met"), t))
                                                            for t in targets]}, indent=1) + "\n")


def _targets(rows, per_particle):
    """The design §9 targets that these runs measure: (name, value, limit, met)."""
    by = {r["run"]: r for r in rows}
    out = []
    if "sph paper 90us" in by:
        wall = by["sph paper 90us"]["wall_s"]
        out.append(("SPH paper case to 90 us, wall s", wall, 3.0, wall <= 3.0))
    if "sph r-z res 16" in by:   # issue target: r–z resolution 16 to 10.95 µs in 120 s on 2 cores
        wall = by["sph r-z res 16"]["wall_s"]
        out.append(("SPH r-z resolution 16 to 10.95 us, wall s", wall, 120.0, wall <= 120.0))
    for k, limit in LATE_LIMITS_S.items():     # design §9: the late flow's levels within make report's budget
        r = by.get(f"sph r-z res {k} 90us")
        if r:
            out.append((f"SPH r-z resolution {k} to 90 us (reached {r['t_reached_us']:.4g} us), wall s", r["wall_s"],
                        limit, r["wall_s"] <= limit and r["t_reached_us"] >= 90.0 - 1e-9))
    if "sph r-z res 4" in by and "sph res 1" in by:   # at a similar particle count, r–z at least the 3D rate
        rz, d3 = by["sph r-z res 4"]["particle_steps_per_s"], by["sph res 1"]["particle_steps_per_s"]
        out.append(("SPH r-z (1408 particles) particle-steps/s over 3D's (1472)", rz / d3, 1.0, rz >= d3))
    big = [r for r in rows if r.get("particles", 0) >= 90_000]
    if big:
        rate = big[0]["particle_steps_per_s"]
        out.append(("SPH particle-steps/s at >= 90k particles", rate, 2.5e6, rate >= 2.5e6))
    first_sph = next((r for r in rows if "particles" in r and r["cold_process_s"]), None)
    if first_sph:
        cold = first_sph["cold_process_s"]
        out.append((f"cold start of the first SPH run ({first_sph['run']}, empty JIT cache), process s", cold, 15.0,
                    cold <= 15.0))
    if per_particle is not None:
        out.append(("SPH bytes per particle", per_particle, 1024.0, per_particle <= 1024.0))
    for r in rows:   # design §9: at 7k–29k elements
        if 7_000 <= r.get("elements", 0) <= 29_000 and "ale" not in r["run"]:
            rate = r["element_steps_per_s"]
            out.append((f"{r['run']} ({r['elements']} elements) element-steps/s", rate, 1e7, rate >= 1e7))
    if "fem ale 0.01 cm 90us" in by:   # design §9: the ALE paper mesh to 90 µs in a minute
        r = by["fem ale 0.01 cm 90us"]
        out.append((f"ALE paper mesh to 90 us (reached {r['t_reached_us']:.4g} us), wall s", r["wall_s"], 60.0,
                    r["wall_s"] <= 60.0 and r["t_reached_us"] >= 90.0 - 1e-9))
    return out


if __name__ == "__main__":
    main()

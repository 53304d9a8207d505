"""`python -m sph.profile CASE [--resolution K] [--t-end US] [--set KEY=VALUE ...]`

Where an SPH run's time goes: every compiled pass the time loop calls is timed per call
(after a short warm-up run, so JIT compilation is not counted), and the rest of the loop is
reported as Python overhead. The run itself is the ordinary one; its record goes to a
temporary directory.
"""
from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

from impact.case import CaseError, load_case, parse_override

from . import particle_run, run as sph_run, rz_run, step

# The modules whose calls of the passes the profile times (each pass by its name there).
MODULES = (sph_run, particle_run, rz_run, step)

# The passes the 3D loop calls by name (sph/run.py, steps 4–5 in sph/step.py and the helpers of
# sph/particle_run.py)
# (compiled passes only: a Python helper that calls some would count them twice).
PASSES = ("verlet_drift", "build_cells", "mirror_sources", "neighbour_list", "pressure_and_sound_speed",
          "with_ghosts", "summation_density", "momentum_rate", "kinetic_and_internal_energy", "history_row",
          "diagnose", "cfl_time_step", "mirrored_velocity", "continuity_and_heating_rates",
          "unilateral_wall_rate", "smoothing_length_rate", "viscosity_switch_rate", "energy_update",
          "stop_at_wall", "balsara_factor", "drift", "kicked",
          # and those of the r–z loop (sph/rz_run.py)
          "image_sources", "with_images", "rz_momentum_rate", "rz_continuity_and_heating_rates", "reflected",
          "area_rate", "hold_axis", "rz_mass_radius", "tracer_candidates", "interpolate_at_tracers",
          "advance_tracers", "connected_body", "ring_reference_h", "rz_renormalised_density_gradient",
          "rz_smoothing_length_rate")


def profile(case, warm_case):
    seconds, calls = collections.Counter(), collections.Counter()
    for name in PASSES:
        for module in (m for m in MODULES if hasattr(m, name)):
            original = getattr(module, name)

            def timed(*args, _f=original, _name=name, **kwargs):
                start = time.perf_counter()
                out = _f(*args, **kwargs)
                seconds[_name] += time.perf_counter() - start
                calls[_name] += 1
                return out

            setattr(module, name, timed)
    with tempfile.TemporaryDirectory() as tmp:
        sph_run.run(warm_case, Path(tmp) / "warm", quiet=True)
        seconds.clear()
        calls.clear()
        summary = sph_run.run(case, Path(tmp) / "run", quiet=True)
    return summary, seconds, calls


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sph.profile", description=__doc__.splitlines()[2])
    parser.add_argument("case")
    parser.add_argument("--resolution", type=int)
    parser.add_argument("--t-end", type=str)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    try:
        overrides = dict(parse_override(s) for s in args.set)
        if args.resolution is not None:
            overrides["sph.resolution"] = args.resolution
        if args.t_end is not None:
            overrides["sph.t_end"] = parse_override(f"v={args.t_end}")[1]
        case = load_case(args.case, overrides)
        warm = load_case(args.case, dict(overrides, **{"sph.t_end": min(case["sph.t_end"], 0.05)}))
    except CaseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    summary, seconds, calls = profile(case, warm)
    steps = max(summary["steps"], 1)
    print(f"{summary['n_particles']} particles, {summary['steps']} steps, {summary['neighbour_builds']} neighbour "
          f"builds, time loop {summary['loop_s']:.2f} s, {summary['particle_steps_per_s']:.3g} particle-steps/s")
    print(f"{'pass':<30}{'calls':>7}{'s':>9}{'ms/call':>10}{'ms/step':>10}")
    for name, s in seconds.most_common():
        print(f"{name:<30}{calls[name]:>7}{s:>9.3f}{1e3 * s / calls[name]:>10.3f}{1e3 * s / steps:>10.3f}")
    rest = summary["loop_s"] - sum(seconds.values())
    print(f"{'rest of the loop (Python)':<30}{'':>7}{rest:>9.3f}{'':>10}{1e3 * rest / steps:>10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The scalar quantities read off one run record: those the convergence study and the
sensitivity table report (design §6), and the long-run state the dissipation study compares.

Each takes a loaded history (impact.records.read_history) and the case; none runs a solver.
"""
from __future__ import annotations

import math

import numpy as np

from impact.probes import bottom_centre_probe, plateau_pressure

T_P8 = 10.95            # µs: the end of the paper's Figs. 4 and 5
VR_WINDOW = (1.0, 5.0)  # µs: p8's steady radial flow after the impact phase (paper §4.2)


def value_at(history, column, t):
    """A history column at time t, linearly interpolated; ValueError outside the run."""
    ts = history["t"].to_numpy()
    if column not in history:
        raise ValueError(f"no column {column!r}")
    if not (ts[0] <= t <= ts[-1] + 1e-9):
        raise ValueError(f"t = {t} us is outside the run (0–{ts[-1]:.4g} us)")
    return float(np.interp(t, ts, history[column].to_numpy()))


def reaches(history, t) -> bool:
    """Whether a history runs to time t (within 1e-9 µs)."""
    return float(history["t"].iloc[-1]) >= t - 1e-9


def window_mean(history, column, t0, t1):
    """Trapezoidal time mean of a column over [t0, t1] (uneven time steps weigh evenly)."""
    ts = history["t"].to_numpy()
    if not reaches(history, t1):
        raise ValueError(f"the run ends at {ts[-1]:.4g} us, before {t1} us")
    inside = (ts >= t0) & (ts <= t1)
    y = history[column].to_numpy()[inside]
    return float(np.trapezoid(y, ts[inside]) / (ts[inside][-1] - ts[inside][0]))


def p8_displacement(history, case):
    """p8's radial displacement at 10.95 µs (cm): the end point of Fig. 4."""
    return value_at(history, "p8.ur", T_P8)


def p8_ring_displacement(history, case):
    """The mean radial displacement of p8's ring at 10.95 µs (cm): the SPH estimate of the
    axisymmetric field, free of one particle's azimuthal noise; a FEM record (axisymmetric,
    no ring columns) gives its material point."""
    column = "p8.ring.ur" if "p8.ring.ur" in history else "p8.ur"
    return value_at(history, column, T_P8)


def p8_mean_radial_velocity(history, case):
    """p8's mean radial velocity over 1–5 µs (cm/µs): the level of Fig. 5's steady flow."""
    return window_mean(history, "p8.vr", *VR_WINDOW)


def kinetic_energy_ratio(history, case):
    """KE/KE0 at 10.95 µs: how much of the impact's kinetic energy the method still carries
    (the dissipation the two methods are compared on)."""
    return value_at(history, "energy.kinetic", T_P8) / float(history["energy.kinetic"].iloc[0])


def plateau(history, case):
    """The bottom-centre plateau pressure (Mbar, design §7)."""
    probe = bottom_centre_probe(case.probes)
    return plateau_pressure(history["t"], history[f"{probe}.p"], case.radius, case["material.eos.C"])


# The quantities of the convergence study (design §6): key -> (label, unit scale, unit, function).
CONVERGENCE_QUANTITIES = {
    "p8.ur": ("p8 u_r at 10.95 µs", 1.0, "cm", p8_displacement),
    "p8.vr_1_5": ("p8 mean v_r over 1–5 µs", 1e4, "m/s", p8_mean_radial_velocity),
    "p8.ring.ur": ("p8 ring-mean u_r at 10.95 µs", 1.0, "cm", p8_ring_displacement),
    "ke.ratio": ("KE/KE0 at 10.95 µs", 1.0, "", kinetic_energy_ratio),
    "plateau": ("bottom-centre plateau", 100.0, "GPa", plateau),
}


def quantity_values(history, case) -> dict:
    """Every CONVERGENCE_QUANTITIES value of a history in its report unit (None where the
    run does not cover it), and the plateau's relative error against ρ0·Us·u."""
    out = {}
    for key, (_, scale, _, fn) in CONVERGENCE_QUANTITIES.items():
        try:
            out[key] = fn(history, case) * scale
        except (KeyError, ValueError):
            out[key] = None
    out["plateau_error"] = (relative(out["plateau"] / 100.0, case.water_hammer_pressure())
                            if out["plateau"] is not None else None)
    return out


def late_state(history, t=85.0):
    """Shape and kinetic energy at t (the last Fig. 6 frame): radius, height (cm), KE/KE0."""
    ke0 = float(history["energy.kinetic"].iloc[0])
    return {"radius": value_at(history, "shape.radius", t), "height": value_at(history, "shape.height", t),
            "ke_ratio": value_at(history, "energy.kinetic", t) / ke0}


def spacing_of(summary) -> float:
    """The run's resolution as a length (cm): SPH particle spacing or FEM element size."""
    if summary["method"] == "sph":
        return float(summary["spacing"])
    size = summary.get("element_size")
    if not size:
        raise ValueError("the FEM record has no element_size")
    return float(max(size))


def cell(value, fmt):
    """A table cell: the value formatted, or "—" where the run does not give it."""
    return "—" if value is None else format(value, fmt)


def finite_cell(x, fmt="{:.4g}"):
    """A table cell of a number that may be missing or not finite: "–" then, else `fmt` of it."""
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def relative(value, reference):
    return value / reference - 1.0 if reference else math.nan


def run_row(path, case) -> dict:
    """The quantities of one record as a table row (missing ones as None, e.g. a short run)."""
    from impact.contract import FINISHED_STATUSES
    from impact.reading import read_history, read_summary
    from .metrics import energy_error

    summary = read_summary(path)
    history = read_history(path, summary if summary["status"] in FINISHED_STATUSES else None)
    row = {"record": str(path), "method": summary["method"], "status": summary["status"],
           "t_reached": summary["t_reached"], "steps": summary["steps"], "wall_s": summary["wall_s"],
           "energy_error": energy_error(history["t"], history["energy.total"])}
    row.update(quantity_values(history, case))
    for suffix, t in (("_10", T_P8), ("", 85.0)):
        try:
            state = late_state(history, t)
        except ValueError:
            state = dict(radius=None, height=None, ke_ratio=None)
        row.update({k + suffix: v for k, v in state.items()})
    return row


def main(argv=None) -> int:
    """`python -m comparisons.vv.quantities --case CASE RUN [RUN ...]`: one Markdown row per record."""
    import argparse
    import sys

    from impact.case import CaseError, load_case
    from impact.contract import RecordError

    parser = argparse.ArgumentParser(prog="python -m comparisons.vv.quantities", description=main.__doc__)
    parser.add_argument("--case", required=True)
    parser.add_argument("runs", nargs="+")
    args = parser.parse_args(argv)
    try:
        case = load_case(args.case)
        rows = [run_row(p, case) for p in args.runs]
    except (CaseError, RecordError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    f = cell
    print("| record | status | reached (µs) | steps | energy error | p8 u_r 10.95 µs (cm) | p8 v_r 1–5 µs (m/s) "
          "| plateau (GPa) | plateau − ρ0Usu | R, H at 10.95 µs (cm) | KE/KE0 at 10.95 µs "
          "| R, H at 85 µs (cm) | KE/KE0 at 85 µs |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['record']} | {r['status']} | {r['t_reached']:.4g} | {r['steps']} | {100 * r['energy_error']:.3f} % "
              f"| {f(r['p8.ur'], '.4f')} | {f(r['p8.vr_1_5'], '.1f')} | {f(r['plateau'], '.4g')} "
              f"| {f(r['plateau_error'] and 100 * r['plateau_error'], '+.1f')} % "
              f"| {f(r['radius_10'], '.3f')}, {f(r['height_10'], '.3f')} | {f(r['ke_ratio_10'], '.3g')} "
              f"| {f(r['radius'], '.3f')}, {f(r['height'], '.3f')} | {f(r['ke_ratio'], '.3g')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

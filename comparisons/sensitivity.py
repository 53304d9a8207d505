"""The sensitivity table (SPEC §6): one row per model or numerical factor changed from the
default case at the paper's 1472 particles, its effect on p8 and the plateau, and the verdict
on the paper's "SPH and FEA agree well".

The rows are a study's one-at-a-time rows (studies/, `[one_at_a_time]`; read by
comparisons/study_section.py: records): each an SPH run and, where the row changes the
physical model, a FEM run of that model. A row whose model is the default's is compared with
the default FEM. The factor a row changes is read off the records: the keys whose resolved
values differ from the default SPH run's.
"""
from __future__ import annotations

from .checks import agreement, model_difference, physical_model
from .quantities import cell, quantity_values

# Keys that only say how long or how finely a run records, not what it solves.
NOT_A_FACTOR = ("sph.t_end", "sph.snapshots", "fem.t_end", "fem.snapshots", "sph.history_every",
                "fem.history_every")


def changed_keys(run, default) -> dict:
    """{key: (default value, this run's value)} over the resolved case values."""
    a = default.summary["resolved_case"]["values"]
    b = run.summary["resolved_case"]["values"]
    prefix = run.method + "."
    keys = [k for k in b if (not k.startswith(("sph.", "fem.")) or k.startswith(prefix)) and k not in NOT_A_FACTOR]
    return {k: (a.get(k), b[k]) for k in keys if a.get(k) != b[k]}


def evaluate_rows(case, default_sph, default_fem, rows, window, limits):
    """One dict per row: factor, quantities, the two agreement values and the verdict.

    `limits` = {"p8.ur": limit, "p8.vr": limit}: the derived agreement limits of the
    resolution-1 checks, so a row's verdict is the same test as the default's."""
    out = []
    for name, sph, fem in [("default", default_sph, None)] + list(rows):
        reference = fem if fem is not None else default_fem
        row = {"name": name, "factor": "—" if sph is default_sph else
               ", ".join(f"{k} = {v[1]}" for k, v in changed_keys(sph, default_sph).items()) or "(none)"}
        row.update(quantity_values(sph.history, case))
        row["status"] = sph.summary["status"]
        if reference is None or model_difference(physical_model(sph.summary), physical_model(reference.summary)):
            row.update(C_ur=None, C_vr=None, verdict="no FEM of this model")
        else:
            try:
                c_ur = agreement(sph, reference, "p8.ur", window)["C"]
                c_vr = agreement(sph, reference, "p8.vr", window)["C"]
            except (KeyError, ValueError) as exc:
                row.update(C_ur=None, C_vr=None, verdict=f"cannot evaluate: {exc}")
                out.append(row)
                continue
            agree = c_ur <= limits["p8.ur"] and c_vr <= limits["p8.vr"]
            row.update(C_ur=c_ur, C_vr=c_vr, verdict="agree" if agree else "do not agree")
        out.append(row)
    return out


def table(rows, limits) -> list[str]:
    f = cell
    lines = [f"| row | factor changed | status | p8 u_r 10.95 µs (cm) | p8 v_r 1–5 µs (m/s) | plateau − ρ0Usu "
             f"| C(p8.ur) ≤ {limits['p8.ur']:.3f} | C(p8.vr) ≤ {limits['p8.vr']:.3f} | \"agree well\"? |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        pe = None if r["plateau_error"] is None else 100 * r["plateau_error"]
        lines.append(f"| {r['name']} | {r['factor']} | {r['status']} | {f(r['p8.ur'], '.4f')} | {f(r['p8.vr_1_5'], '.1f')} "
                     f"| {f(pe, '+.1f')} % | {f(r['C_ur'], '.3f')} | {f(r['C_vr'], '.3f')} | {r['verdict']} |")
    return lines

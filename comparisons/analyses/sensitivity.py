"""The sensitivity table (design §6): one row per model or numerical factor changed from the
default case at the paper's 1472 particles, its effect on p8 and the plateau, its
Sprague–Geers C against the FEM of its model, and whether the effect exceeds the SPH's own
numerical uncertainty (the convergence procedure's U of the default's levels): a factor
whose effect is inside that uncertainty cannot be told from resolution noise.

The rows are a study's one-at-a-time rows (studies/, `[one_at_a_time]`; read by
comparisons/report/study_section.py: records): each an SPH run and, where the row changes the
physical model, a FEM run of that model. A row whose model is the default's is compared with
the default FEM. The factor a row changes is read off the records: the keys whose resolved
values differ from the default SPH run's.
"""
from __future__ import annotations

from ..vv.checks import agreement
from ..vv.models import model_difference, physical_model
from ..vv.quantities import cell, quantity_values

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


def evaluate_rows(case, default_sph, default_fem, rows, window, uncertainty):
    """One dict per row: factor, quantities, the two agreement values, each quantity's change
    from the default row and the verdict. `uncertainty` = {"p8.ur": U, "p8.vr_1_5": U}, the
    SPH's relative numerical uncertainty of each (None where its levels are not verified)."""
    out = []
    base = quantity_values(default_sph.history, case)
    for name, sph, fem in [("default", default_sph, None)] + list(rows):
        reference = fem if fem is not None else default_fem
        row = {"name": name, "factor": "—" if sph is default_sph else
               ", ".join(f"{k} = {v[1]}" for k, v in changed_keys(sph, default_sph).items()) or "(none)"}
        row.update(quantity_values(sph.history, case))
        row["status"] = sph.summary["status"]
        effects = {k: (row[k] / base[k] - 1.0 if row.get(k) is not None and base.get(k) else None)
                   for k in uncertainty}
        row["effects"] = effects
        if sph is default_sph:
            row["verdict"] = "the reference row"
        elif any(u is None for u in uncertainty.values()) or any(e is None for e in effects.values()):
            row["verdict"] = "cannot decide (the SPH levels give no uncertainty)"
        else:
            beyond = [k for k, e in effects.items() if abs(e) > uncertainty[k]]
            row["verdict"] = (f"beyond U_SPH on {', '.join(beyond)}" if beyond else "within U_SPH")
        if reference is None or model_difference(physical_model(sph.summary), physical_model(reference.summary)):
            row.update(C_ur=None, C_vr=None)
        else:
            try:
                row["C_ur"] = agreement(sph, reference, "p8.ur", window)["C"]
                row["C_vr"] = agreement(sph, reference, "p8.vr", window)["C"]
            except (KeyError, ValueError):
                row.update(C_ur=None, C_vr=None)
        out.append(row)
    return out


def table(rows, uncertainty) -> list[str]:
    f = cell

    def u(k):
        return "not verified" if uncertainty[k] is None else f"{100 * uncertainty[k]:.2f} %"

    lines = [f"| row | factor changed | status | p8 u_r 10.95 µs (cm) | Δ (U_SPH {u('p8.ur')}) | p8 v_r 1–5 µs (m/s) "
             f"| Δ (U_SPH {u('p8.vr_1_5')}) | plateau − ρ0Usu | C(p8.ur) | C(p8.vr) | effect |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        pe = None if r["plateau_error"] is None else 100 * r["plateau_error"]
        d_ur, d_vr = (None if r["effects"][k] is None else 100 * r["effects"][k] for k in ("p8.ur", "p8.vr_1_5"))
        lines.append(f"| {r['name']} | {r['factor']} | {r['status']} | {f(r['p8.ur'], '.4f')} | {f(d_ur, '+.2f')} % "
                     f"| {f(r['p8.vr_1_5'], '.1f')} | {f(d_vr, '+.2f')} % | {f(pe, '+.1f')} % | {f(r['C_ur'], '.3f')} "
                     f"| {f(r['C_vr'], '.3f')} | {r['verdict']} |")
    return lines

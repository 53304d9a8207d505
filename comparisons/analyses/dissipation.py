"""`python -m comparisons.analyses.dissipation --case CASE --dir DIR --fem DIR [--fem DIR ...]` (make
dissipation-study): the dissipation study's tables from its records (design §4.9; reads
records only).

DIR holds, per dissipation option FORM (an `sph.dissipation` value, or an `sph.av_switch`
option of the artificial viscosity):
- `FORM.resK`: the paper case to 90 µs at resolution K (status, energy, the body and KE/KE0
  at 85 µs);
- `lattice.FORM.resK` and `rz.FORM.resK`: the lattice families in 3D (1, 2, 4) and r–z (1, 2, 4,
  8, 16) to 10.95 µs,
  the levels of the validation gates (comparisons/vv/checks.py: negative_controls, which judges
  any levels as the report judges the SPH's) against the `--fem` levels;
- `uniaxial.FORM.resK`: the r–z column in uniaxial strain to 1.4 µs (the water-hammer plateau
  and the shock speed).
Missing records are "—". The tables print as Markdown; with `--figures DIR`, the last snapshot
of each 90 µs run with clumped particles is drawn there (clumping_FORM_resK.png).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from pathlib import Path

import numpy as np

from impact.probes import arrival_time

from ..vv.convergence import CONVERGED, MONOTONE, OSCILLATORY

GATES = ("validation.p8.ur", "validation.p8.vr_1_5", "validation.p8.ring.ur", "validation.ke.ratio",
         "verification.plateau")


def _runs(base: Path, prefix: str):
    """{form: [records, coarse first]} of the records named prefix.FORM.resK under base."""
    out = {}
    for d in sorted(base.glob(f"{prefix}*.res*")):
        if not (d / "summary.json").exists():
            continue
        name = d.name[len(prefix):] if prefix else d.name
        form, _, res = name.rpartition(".res")
        if (prefix == "" and "." in form) or not res.isdigit():     # the long runs are FORM.resK only
            continue
        out.setdefault(form, []).append((int(res), d))
    return {f: [d for _, d in sorted(v)] for f, v in out.items()}


def uniaxial_row(case, record):
    """(plateau error at p21_L1 and p2_L8, shock-speed error at p2_L8 and p2_L12), as the
    uniaxial-strain test measures them (tests/test_axisymmetric.py)."""
    from impact.reading import read_history, read_summary

    s, h = read_summary(record), read_history(record)
    us, p_h = case.shock_speed(), case.water_hammer_pressure()
    plateau = []
    for probe in ("p21_L1", "p2_L8"):
        z = s["probes"][probe]["z0"]
        window = (h["t"] > z / us + 0.25) & (h["t"] < 1.3)
        plateau.append(h.loc[window, f"{probe}.p"].mean() / p_h - 1.0)
    speed = []
    for probe in ("p2_L8", "p2_L12"):
        z = s["probes"][probe]["z0"]
        speed.append(z / arrival_time(h["t"], h[f"{probe}.p"], z, us) / us - 1.0)
    return plateau, speed


def verdicts(case, levels, fem):
    """{gate: (status, detail)} of the validation gates on `levels` (records) against `fem`."""
    from ..vv.checks import negative_controls
    from ..vv.runs import load_run

    runs = [load_run(d, "sph") for d in levels]
    results = negative_controls(case, {"x": runs}, fem, min_levels=2)["x"]
    return {r.id: (r.status, r.detail) for r in results}


def arrivals(case, levels, fem):
    """[(sph.arrival.p2_L8, sph.arrival.p2_L12) results] of each level, as the checks judge them."""
    from ..vv.checks import evaluate
    from ..vv.runs import load_run

    runs = [load_run(d, "sph") for d in levels]
    results = evaluate(case, runs + list(fem))
    out = []
    for r in runs:
        mine = {x.id: x for x in results if x.run == r.label and x.id.startswith("sph.arrival.")}
        out.append((mine["sph.arrival.p2_L8"], mine["sph.arrival.p2_L12"]))
    return out


# A pair closer than half the spacing: the liquid, compressed by 1 % at most in this case,
# cannot bring two particles that close (that is 8 times the density); only the pairing of
# the tensile instability does, in the cavitated liquid where the pressure is at its cutoff.
CLUMP = 0.5


def clumping(record):
    """The last snapshot of an SPH record: (t, lowest z, number below the wall, nearest-
    neighbour distances over the record's spacing, positions, that spacing). Wall crossings
    and tensile clumping at the cavitating bottom (issue: what each dissipation form does there)."""
    from impact.reading import read_vtu
    from scipy.spatial import cKDTree

    from impact.reading import read_snapshots, read_summary

    t, vtu = read_snapshots(record)[-1]
    x = read_vtu(vtu).points
    distance, _ = cKDTree(x).query(x, k=2)
    spacing = read_summary(record)["spacing"]
    return t, float(x[:, 2].min()), int(np.count_nonzero(x[:, 2] < 0.0)), distance[:, 1] / spacing, x, spacing


def clumping_figure(path, title, x, nn):
    """The particles of a snapshot in the r–z half plane, those closer than CLUMP spacings to
    a partner in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = np.hypot(x[:, 0], x[:, 1])
    close = nn < CLUMP
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ax.scatter(r[~close], x[~close, 2], s=1, c="0.6", label=f"nearest partner ≥ {CLUMP} spacing")
    ax.scatter(r[close], x[close, 2], s=4, c="tab:red", label=f"< {CLUMP} spacing ({close.sum()})")
    ax.set_xlabel("r (cm)")
    ax.set_ylabel("z (cm)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# The default's criteria (README "Dissipation"), in their order, as code. Each narrows the
# options still in the running; the first that leaves one decides. An option without the
# evidence a criterion needs makes the study undecided at that criterion, never a pass.
CRITERIA = ("1 no failure: the paper case to 90 µs complete at resolutions 1 and 2",
            "2 energy within 1 % in those runs",
            "3 validation verdicts at the finest 3D lattice levels: fewer FAIL, then more PASS",
            "4 KE/KE0 at 10.95 µs (finest 3D lattice level) closest to the finest FEM's, beyond the FEM's own U",
            "5 convergence class of p8 u_r and v_r: monotone or converged, then oscillatory, then the rest",
            "6 the plateau at the finest level closest to the exact ρ0·Us·u, beyond the levels' own U",
            # Declared when 1–6 had tied two options, before the r–z resolution-16 levels it reads were run.
            "7 validation verdicts at the finest r–z lattice levels (to resolution 16): fewer FAIL, then more PASS")
LONG_RESOLUTIONS = (1, 2)
ENERGY_LIMIT = 0.01
# Rank of a convergence class (comparisons/vv/convergence.py: Convergence.klass): 0 is best.
CLASS_RANK = {MONOTONE: 0, CONVERGED: 0, OSCILLATORY: 1}
WORST_CLASS = 2      # divergent, two levels, a fit: nothing verified


@dataclasses.dataclass
class Evidence:
    """What the criteria read of one option; None (or a missing resolution) where there is no record."""
    form: str
    long_runs: dict            # {resolution: (status, t_reached µs, relative energy error)}
    verdicts: dict | None      # {gate: PASS | INCONCLUSIVE | FAIL | ...} at the finest 3D lattice levels
    ke: float | None           # KE/KE0 at 10.95 µs, finest 3D lattice level
    classes: tuple | None      # (class of p8.ur, class of p8.vr_1_5) over the 3D lattice levels
    plateau_error: float | None  # plateau/ρ0Usu − 1, finest 3D lattice level
    plateau_u: float | None = None   # its relative uncertainty U from the 3D lattice levels; None: not verified
    rz_verdicts: dict | None = None  # as `verdicts`, at the finest r–z lattice levels (criterion 7)


def choose_default(evidence, ke_fem, ke_tie, t_end):
    """(the chosen form or None, [one line per criterion applied]) by CRITERIA. `ke_fem` and
    `ke_tie` are the FEM's KE/KE0 estimate and its uncertainty U: two options whose distances
    from it differ by less than U are not told apart by criterion 4 (the reference cannot
    resolve them), and go on to criterion 5. Likewise at criterion 6, where the reference is exact:
    two plateaux closer than the root-sum-square of their own U (an unverified U is no bound) are
    not told apart. None: undecided, and the last line says why."""
    def complete(e):
        # A run that failed is a failure; one that ended complete before t_end (its own, shorter
        # end time) or is missing says nothing of the 90 µs: no record.
        runs = [e.long_runs.get(k) for k in LONG_RESOLUTIONS]
        if any(r is not None and r[0] != "complete" for r in runs):
            return False
        return None if any(r is None or r[1] < t_end - 1e-9 for r in runs) else True

    def energy_ok(e):
        return all(abs(err) <= ENERGY_LIMIT for _, _, err in (e.long_runs[k] for k in LONG_RESOLUTIONS))

    def verdict_score(verdicts):
        v = list(verdicts.values())
        return v.count("FAIL"), -v.count("PASS")

    # (criterion, the evidence it needs, its score, and which options stay: "keep" the true ones, "min"
    # the best, "band" those within ke_tie of the best, "plateau band" those within their U of the best)
    steps = [(CRITERIA[0], complete, complete, "keep"),
             (CRITERIA[1], complete, energy_ok, "keep"),
             (CRITERIA[2], lambda e: e.verdicts, lambda e: verdict_score(e.verdicts), "min"),
             (CRITERIA[3], lambda e: e.ke, lambda e: abs(e.ke - ke_fem), "band"),
             (CRITERIA[4], lambda e: e.classes, lambda e: sum(CLASS_RANK.get(c, WORST_CLASS) for c in e.classes), "min"),
             (CRITERIA[5], lambda e: e.plateau_error, lambda e: abs(e.plateau_error), "plateau band"),
             (CRITERIA[6], lambda e: e.rz_verdicts, lambda e: verdict_score(e.rz_verdicts), "min")]
    alive = list(evidence)
    lines = []
    for name, needed, score, how in steps:
        if len(alive) <= 1:
            break
        missing = [e.form for e in alive if needed(e) is None]
        if how == "band" and ke_fem is None:
            missing = ["the FEM (its KE/KE0 levels give no verified estimate)"]
        if missing:
            lines.append(f"criterion {name}: cannot decide, no record for {', '.join(missing)}")
            return None, lines
        before = [e.form for e in alive]
        if how == "keep":
            alive = [e for e in alive if score(e)]
        elif how == "plateau band":
            top = min(alive, key=score)
            alive = [e for e in alive if e is top or score(e) - score(top) < math.hypot(
                math.inf if e.plateau_u is None else e.plateau_u, math.inf if top.plateau_u is None else top.plateau_u)]
        else:
            best = min(score(e) for e in alive)
            alive = [e for e in alive if (score(e) - best < ke_tie if how == "band" else score(e) == best)]
        out = [f for f in before if f not in {e.form for e in alive}]
        lines.append(f"criterion {name}: still in: {', '.join(e.form for e in alive) or 'none'}"
                     + (f" ({', '.join(out)} out)" if out else ""))
    if len(alive) == 1:
        return alive[0].form, lines
    lines.append("cannot decide: " + (f"{', '.join(e.form for e in alive)} tie on every criterion" if alive
                                      else "no option passes criteria 1 and 2"))
    return None, lines


def _verdict_cell(status, detail):
    """"**STATUS** (the SPH levels' class; E ± U_val)" from a gate's detail sentence."""
    klass = re.search(r"^SPH [^(]*\(([^,]+)", detail)
    return f"**{status}** ({klass.group(1) if klass else '?'}; {detail.split('; ', 1)[-1].split(':')[0]})"


def main(argv=None, prog="python -m comparisons.analyses.dissipation") -> int:
    from impact.case import CaseError, load_case
    from impact.contract import RecordError
    from impact.reading import read_history, read_summary

    from ..vv.quantities import late_state
    from ..vv.runs import fem_levels, load_run

    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", required=True)
    parser.add_argument("--dir", required=True, help="the study's records (module docstring)")
    parser.add_argument("--fem", action="append", default=[], help="FEM levels of the case's model (10.95 µs)")
    parser.add_argument("--figures", help="write the clumping snapshot of each 90 µs run that clumps here")
    args = parser.parse_args(argv)
    try:
        case = load_case(args.case)
        fem = fem_levels([load_run(d, "fem") for d in args.fem])
    except (CaseError, RecordError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    base = Path(args.dir)
    print("### The paper case to 90 µs\n")
    print("| option | res | status | reached (µs) | energy error | R, H at 85 µs (cm) | KE/KE0 at 85 µs |")
    print("|---|---|---|---|---|---|---|")
    for form, records in _runs(base, "").items():
        for d in records:
            s, h = read_summary(d), read_history(d)
            try:
                late = late_state(h, 85.0)
                body = f"{late['radius']:.3f}, {late['height']:.3f} | {late['ke_ratio']:.3f}"
            except ValueError:
                body = "— | —"
            msg = "" if s["status"] == "complete" else f" ({s['message'][:60]}…)"
            print(f"| {form} | {d.name.rpartition('.res')[2]} | {s['status']}{msg} | {s['t_reached']:.4g} | "
                  f"{100 * s.get('energy_relative_error', np.nan):+.2f} % | {body} |")
    print(f"\n### Wall crossings and clumping at the cavitating bottom: the last snapshot of each run above "
          f"(pairs closer than {CLUMP} spacing, CLUMP)\n")
    print("| option | res | t (µs) | lowest z (cm) | below the wall | particles with a partner closer than "
          f"{CLUMP} spacing | nearest partner, min (spacings) | in the bottom layer (z < 2 spacings): median |")
    print("|---|---|---|---|---|---|---|---|")
    for form, records in _runs(base, "").items():
        for d in records:
            t, z_min, below, nn, x, spacing = clumping(d)
            bottom = x[:, 2] < 2 * spacing
            clumped = np.count_nonzero(nn < CLUMP)
            res = d.name.rpartition('.res')[2]
            print(f"| {form} | {res} | {t:g} | {z_min:.2g} | {below} | {clumped} of {len(nn)} | "
                  f"{nn.min():.3f} | {np.median(nn[bottom]) if bottom.any() else np.nan:.2f} |")
            if args.figures and clumped:
                Path(args.figures).mkdir(parents=True, exist_ok=True)
                clumping_figure(Path(args.figures) / f"clumping_{form}_res{res}.png",
                                f"{form}, resolution {res}, t = {t:g} µs", x, nn)
    print("\n### Uniaxial strain (r–z column, paper layout): plateau and shock speed against ρ0·Us·u and Us\n")
    print("| option | res | plateau p21_L1 | plateau p2_L8 | Us at p2_L8 | Us at p2_L12 |")
    print("|---|---|---|---|---|---|")
    for form, records in _runs(base, "uniaxial.").items():
        for d in records:
            (a, b), (c, e) = uniaxial_row(case, d)
            print(f"| {form} | {d.name.rpartition('.res')[2]} | {100 * a:+.2f} % | {100 * b:+.2f} % | {100 * c:+.2f} % | "
                  f"{100 * e:+.2f} % |")
    print("\n### The arrival at layers 8 and 12 (the gate sph.arrival: the lag of best correlation with "
          "the finest FEM's pressure, against 2h0/Us), 3D lattice levels\n")
    print("| option | res | τ at p2_L8 (µs) | τ at p2_L12 (µs) | limit 2h0/Us (µs) | gate |")
    print("|---|---|---|---|---|---|")
    for form, records in _runs(base, "lattice.").items():
        for d, (a, b) in zip(records, arrivals(case, records, fem)):
            print(f"| {form} | {d.name.rpartition('.res')[2]} | {a.value:.4f} | {b.value:.4f} | {a.limit:.4f} | "
                  f"{a.status} / {b.status} |")
    gate_verdicts = {}     # {(prefix, form): the gates' {id: (status, detail)}}, for the tables and the decision
    for geometry, prefix in (("3D", "lattice."), ("r–z", "rz.")):
        print(f"\n### The validation gates, {geometry} lattice levels against the FEM\n")
        print("| option | levels | KE/KE0 10.95 µs per level | " + " | ".join(GATES) + " |")
        print("|---|---|---|" + "---|" * len(GATES))
        for form, records in _runs(base, prefix).items():
            kes = []
            for d in records:
                h = read_history(d)
                kes.append(f"{h['energy.kinetic'].iloc[-1] / h['energy.kinetic'].iloc[0]:.3f}")
            v = gate_verdicts[prefix, form] = verdicts(case, records, fem) if len(records) >= 2 else {}
            cells = [_verdict_cell(*v[g]) if g in v else "—" for g in GATES]
            print(f"| {form} | {len(records)} | {' / '.join(kes)} | " + " | ".join(cells) + " |")
    print_decision(case, base, fem, gate_verdicts)
    return 0


def evidence_of(case, base: Path, fem, settings, gate_verdicts=None) -> list:
    """An Evidence per option with a record in the study (the long runs' and the 3D lattice's).
    `gate_verdicts`: the gates' verdicts on the lattice levels, {(prefix, form): ...}, where the
    tables have judged them already."""
    gate_verdicts = gate_verdicts or {}

    def judged(prefix, form, levels):
        found = gate_verdicts.get((prefix, form))
        return found if found else verdicts(case, levels, fem)

    from impact.reading import read_history, read_summary

    from ..vv.convergence import convergence_of
    from ..vv.quantities import CONVERGENCE_QUANTITIES, quantity_values
    from ..vv.runs import load_run

    long_runs, lattice, rz = _runs(base, ""), _runs(base, "lattice."), _runs(base, "rz.")
    out = []
    for form in sorted(set(long_runs) | set(lattice)):
        runs = {}
        for d in long_runs.get(form, []):
            s = read_summary(d)
            runs[int(d.name.rpartition(".res")[2])] = (s["status"], s["t_reached"],
                                                       s.get("energy_relative_error", np.inf))
        levels = lattice.get(form, [])
        verdict = ke = classes = plateau_error = plateau_u = None
        if len(levels) >= 2:
            verdict = {g: status for g, (status, _) in judged("lattice.", form, levels).items()}
            sph = [load_run(d, "sph") for d in levels]
            classes = tuple(convergence_of(sph, case, key, settings, "sph").klass for key in ("p8.ur", "p8.vr_1_5"))
            plateau = convergence_of(sph, case, "plateau", settings, "sph")
            if plateau.uncertainty is not None:
                plateau_u = plateau.uncertainty / case.water_hammer_pressure()
        if levels:
            finest = read_history(levels[-1])
            ke = CONVERGENCE_QUANTITIES["ke.ratio"][3](finest, case)
            plateau_error = quantity_values(finest, case)["plateau_error"]
        rz_verdict = None
        if len(rz.get(form, [])) >= 2:
            # In r–z the ring mean is the point's value (one tracer per probe): its gate is p8.ur's
            # again, and counts once.
            rz_verdict = {g: status for g, (status, _) in judged("rz.", form, rz[form]).items()
                          if g != "validation.p8.ring.ur"}
        out.append(Evidence(form, runs, verdict, ke, classes, plateau_error, plateau_u, rz_verdict))
    return out


def _counts(verdicts):
    """"FAIL / INCONCLUSIVE or other / PASS" counts of a {gate: status}, or "—"."""
    if not verdicts:
        return "—"
    v = list(verdicts.values())
    return f"{v.count('FAIL')} / {len(v) - v.count('FAIL') - v.count('PASS')} / {v.count('PASS')}"


def print_decision(case, base: Path, fem, gate_verdicts=None):
    """The default by CRITERIA on the study's records, with each option's evidence."""
    from ..vv.checks import load_tolerances
    from ..vv.convergence import convergence_of

    settings = load_tolerances()["convergence"]
    evidence = evidence_of(case, base, fem, settings, gate_verdicts)
    ke_ref = convergence_of(list(fem), case, "ke.ratio", settings, "fem") if len(fem) >= 2 else None
    # The gates' D: the finest FEM level's value, with the U of the FEM's levels (None: not verified).
    ke_fem = ke_ref.values[0] if ke_ref is not None and ke_ref.uncertainty is not None else None
    ke_tie = ke_ref.uncertainty if ke_fem is not None else None
    t_end = case["sph.t_end"]
    print("\n### The default by the README's criteria, in their order\n")
    print("| option | 90 µs runs (res: status, reached, energy) | verdicts at the finest 3D levels (FAIL / INC / PASS)"
          " | KE/KE0 10.95 µs, finest | class p8 u_r, v_r | plateau error, finest, ± U of the levels "
          "| verdicts at the finest r–z levels (FAIL / INC / PASS) |")
    print("|---|---|---|---|---|---|---|")
    for e in evidence:
        runs = "; ".join(f"{k}: {st}, {t:.4g} µs, {100 * err:+.2f} %" for k, (st, t, err) in sorted(e.long_runs.items()))
        counts, rz_counts = (_counts(v) for v in (e.verdicts, e.rz_verdicts))
        print(f"| {e.form} | {runs or '—'} | {counts} | {'—' if e.ke is None else f'{e.ke:.3f}'} | "
              f"{', '.join(e.classes) if e.classes else '—'} | "
              f"{'—' if e.plateau_error is None else f'{100 * e.plateau_error:+.2f} %'}"
              f"{'' if e.plateau_u is None else f' ± {100 * e.plateau_u:.2f} %'} | {rz_counts} |")
    fem_line = (f"{ke_fem:.4f} ± {ke_tie:.4f}" if ke_fem is not None else "not verified")
    print(f"\nThe FEM's KE/KE0 at 10.95 µs: {fem_line} (criterion 4's reference and its band).\n")
    chosen, lines = choose_default(evidence, ke_fem, ke_tie, t_end)
    for line in lines:
        print(f"- {line}")
    print(f"\n**Chosen: `{chosen}`.**" if chosen else "\n**Undecided** (the last line above says why).")


if __name__ == "__main__":
    raise SystemExit(main())

"""How the ALE's late body measures move with the erosion threshold `fem.ale_erosion_dt_ratio`
(design §5, "Erosion" and "The horizon"; reads run records only).

    python -m comparisons.analyses.erosion --ale runs/paper/fem_ale --study runs/study_ale_erosion \\
        --ensemble runs/study_ale_ensemble [--tangling reports/tangling/result.json] --out reports/erosion

The ratios' runs (studies/ale_erosion.toml: 0.01 and 0.04) and the default's record (0.02) are on
one mesh. Up to the end of that mesh's ensemble (studies/ale_ensemble.toml, 50 µs) each value is
set against the ensemble, the distribution of a run at the default ratio under round-off: a
ratio whose value lies outside the ensemble's mean ± spread (2σ, or the range below 5 members,
each side of the mean) moves it beyond what round-off alone does (for 2σ, a member falls outside
1 time in 20). After the ensemble's end there is no spread, and a difference is a sample that
decides nothing. After the horizon t_ref every ALE value is a sample, never a reference
(comparisons/analyses/horizon.py).
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from impact.reading import read_history, read_summary

from .horizon import spread_of
from ..report.markdown import write_page
from .open_question import study_members
from ..vv.quantities import spacing_of, value_at

TIMES = (30.0, 50.0, 85.0)    # µs: the late Fig. 6 frames
RATIO_KEY = "fem.ale_erosion_dt_ratio"


def _ke_ratio(h, t):
    return value_at(h, "energy.kinetic", t) / float(h["energy.kinetic"].iloc[0])


def _eroded_share(h, t):
    return value_at(h, "energy.eroded", t) / float(h["energy.total"].iloc[0])


# (label, unit, scale, function of a history and a time): the body measures and what erosion took.
MEASURES = (
    ("p8.ur", "cm", 1.0, lambda h, t: value_at(h, "p8.ur", t)),
    ("shape.radius_body", "cm", 1.0, lambda h, t: value_at(h, "shape.radius_body", t)),
    ("shape.height_body", "cm", 1.0, lambda h, t: value_at(h, "shape.height_body", t)),
    ("shape.detached_mass", "%", 100.0, lambda h, t: value_at(h, "shape.detached_mass", t)),
    ("KE/KE0", "", 1.0, _ke_ratio),
    ("eroded energy / E0", "%", 100.0, _eroded_share),
)


def beyond_round_off(value, members) -> tuple[bool | None, float, float]:
    """(outside the ensemble's mean ± spread, or None where the ensemble cannot say; mean,
    spread) of one run's value against the values of the ensemble's members."""
    members = np.asarray([m for m in members if np.isfinite(m)], dtype=float)
    if len(members) < 2 or not np.isfinite(value):
        return None, float("nan"), float("nan")
    mean, spread = spread_of(members)
    return bool(abs(value - mean) > spread), mean, spread


def _at(fn, h, t):
    try:
        return fn(h, t)
    except ValueError:          # the run ends before t
        return float("nan")


def ratio_runs(default_record, study) -> list[tuple[float, object]]:
    """[(ratio, history)] of the default's record and the study's complete runs, by ratio."""
    runs = [(float(read_summary(default_record)["resolved_case"]["values"][RATIO_KEY]),
             read_history(default_record))]
    with open(Path(study) / "study.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row["status"] == "complete" and row["record"]:
                runs.append((float(row[RATIO_KEY]), read_history(Path(study) / row["record"])))
    return sorted(runs, key=lambda x: x[0])


def table(runs, ensemble, default, mesh, t_ref=None) -> list[str]:
    """The markdown table: each measure at each time, a column per ratio, and the ensemble's
    (at the ratio `default`) mean ± spread with whether each other ratio lies outside it."""
    ratios = [r for r, _ in runs]
    ends = min(float(h["t"].iloc[-1]) for h in ensemble)
    lines = [f"| measure @ time | {' | '.join(f'ratio {r:g}' for r in ratios)} | ensemble at {default:g} on {mesh:g} cm "
             f"(mean ± spread, {len(ensemble)} members) | outside it |",
             "|---|" + "---|" * len(ratios) + "---|---|"]
    for t in TIMES:
        for label, unit, scale, fn in MEASURES:
            values = [_at(fn, h, t) for _, h in runs]
            members = [_at(fn, h, t) for h in ensemble]
            _, mean, spread = beyond_round_off(0.0, members)      # the ensemble's cell, once
            verdicts = []
            for r, v in zip(ratios, values):
                if r == default:
                    continue
                out = beyond_round_off(v, members)[0]
                verdicts.append(f"{r:g}: " + ("cannot say (no ensemble)" if out is None else
                                              ("**yes**" if out else "no")))
            sample = " (sample)" if t_ref is not None and t > t_ref else ""
            cells = [f"{scale * v:.4g}" if np.isfinite(v) else "—" for v in values]
            ens = f"{scale * mean:.4g} ± {scale * spread:.2g}" if np.isfinite(mean) else f"— (ends at {ends:.3g} µs)"
            lines.append(f"| {label}{f' ({unit})' if unit else ''} @ {t:g} µs{sample} | {' | '.join(cells)} | "
                         f"{ens} | {'; '.join(verdicts)} |")
    return lines


def main(argv=None, prog="python -m comparisons.analyses.erosion") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--ale", required=True, help="the default ratio's ALE record on the study's mesh")
    ap.add_argument("--study", required=True, help="the erosion study's directory (studies/ale_erosion.toml)")
    ap.add_argument("--ensemble", required=True, help="the ALE ensemble study with members on that mesh")
    ap.add_argument("--tangling", help="reports/tangling/result.json, for the horizon t_ref")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    runs = ratio_runs(args.ale, args.study)
    default = float(read_summary(args.ale)["resolved_case"]["values"][RATIO_KEY])
    mesh = spacing_of(read_summary(args.ale))
    families, _ = study_members(Path(args.ensemble))
    ensemble = families.get(f"ale_{mesh:g}cm", [])
    if not ensemble:
        raise SystemExit(f"{args.ensemble}: no ensemble members on the {mesh:g} cm mesh of {args.ale}")
    ensemble = [read_history(args.ale)] + ensemble      # member 0: the default's record
    t_ref = json.loads(Path(args.tangling).read_text()).get("t_ref") if args.tangling else None
    text = ["## ALE body measures against the erosion threshold `fem.ale_erosion_dt_ratio`", "",
            f"Mesh {mesh:g} cm. \"outside it\": the ratio's value lies outside the ensemble's mean ± spread (2σ, or "
            f"the range below 5 members) at the default {default:g}, that is, it moves beyond what round-off alone does."
            + (f" After the horizon t_ref = {t_ref:.3g} µs every value is a sample (comparisons/analyses/horizon.py)."
               if t_ref is not None else ""), "", *table(runs, ensemble, default, mesh, t_ref)]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tables.md").write_text("\n".join(text) + "\n")
    write_page(out, text, "ALE erosion threshold")
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`jetbench tangling RUN [RUN ...]` (`python -m comparisons.tangling`): the disorder of the
radial-velocity lines of any records (design §6, "The open question: disorder and its power"),
so that a user can judge their own runs, or a history edited by hand.

The records given are one family: those at one spacing are members, the spacings are levels
(comparisons/analyses/disorder.py: family_disorder). For each declared window (tolerances.toml
[open_question]) and line set it prints D̄ (the mean of D(t) = Σ_i max(0, v_i − v_{i+1})/u0),
the noise floor, X̄ = D̄ − floor ± U, the crossings beyond the noise band and whether disorder is
detected (X̄ − U > 0). `--json` writes the same as a list of objects with the fields `window`,
`D`, `U`, `crossings`, `detected` and `lines` (and `floor`, `X`, `U_time`, `U_num`, `U_ens`,
`levels`), to FILE, or to stdout without one. Exit 0, or 2 for a usage or record error.
"""
from __future__ import annotations

import argparse
import json
import sys

from .analyses.disorder import LINE_SETS, declarations, family_disorder, judged_sets
from .vv.quantities import finite_cell as _cell


def rows_of(records, line_sets, decl, formal_order) -> list[dict]:
    """The command's rows, window by window and line set by line set."""
    rows = []
    tables = {ls: family_disorder(records, ls, decl, formal_order) for ls in line_sets}
    for w, (wid, _, _) in enumerate(decl["windows"]):
        for ls in line_sets:
            f = tables[ls][w]
            rows.append({"window": wid, "lines": ls, "D": f.D, "floor": None if f.D is None else f.D - f.X,
                         "X": f.X, "U": f.U, "U_time": f.U_time, "U_num": f.U_num, "U_ens": f.U_ens,
                         "crossings": f.crossings, "detected": f.detected, "levels": f.levels, "note": f.note})
    return rows


def main(argv=None, prog="python -m comparisons.tangling") -> int:
    from impact.contract import RecordError

    from .analyses.open_question import _records
    from .vv.checks import load_tolerances

    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", metavar="RUN", help="a run record's directory")
    ap.add_argument("--lines", choices=(*LINE_SETS, "all"), default="all", help="the line set (default: all those the records have)")
    ap.add_argument("--json", nargs="?", const="-", metavar="FILE", help="write the rows as JSON (stdout without FILE)")
    args = ap.parse_args(argv)
    try:
        tol = load_tolerances()
        decl = declarations(tol)
        records = _records(args.runs)
        methods = {s.get("method") for _, s in records}
        if len(methods) != 1:
            raise ValueError(f"the runs mix methods {sorted(map(str, methods))}; allowed: records of one method")
        order = tol["convergence"]["formal_order"][methods.pop()]
        # `all`: the sets that differ on these records (no ring means in r–z or on a mesh; the
        # layer where every record has one).
        line_sets = tuple(judged_sets([s for _, s in records])) if args.lines == "all" else (args.lines,)
        rows = rows_of(records, line_sets, decl, order)
    except (RecordError, ValueError, OSError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        text = json.dumps(rows, indent=1, default=float)
        if args.json == "-":
            print(text)
            return 0
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(f"{'window':<8}{'lines':<12}{'D':>10} {'floor':>10} {'X ± U':>20}{'crossings':>11}  detected")
    for r in rows:
        xu = f"{_cell(r['X'])} ± {_cell(r['U'], '{:.2g}')}"
        print(f"{r['window']:<8}{r['lines']:<12}{_cell(r['D']):>10} {_cell(r['floor'], '{:.3g}'):>10} {xu:>20}"
              f"{_cell(r['crossings'], '{}'):>11}  {'–' if r['detected'] is None else ('yes' if r['detected'] else 'no')}"
              + (f"  ({r['note']})" if r["note"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`python -m comparisons report ...`: the paper's figures from run records (SPEC §6, §8)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from impact.case import CaseError, load_case
from impact.records import RecordError, read_history, read_snapshots, read_summary

from . import figures
from .render import render_deformation


def report(args) -> int:
    case = load_case(args.case)
    sph_dir = args.sph[0]
    summary = read_summary(sph_dir)
    history = read_history(sph_dir)
    snapshots = read_snapshots(sph_dir)
    fem = None
    if args.fem:
        read_summary(args.fem)
        fem = read_history(args.fem)
    if summary["case"] != case.name:
        print(f"comparisons: warning: {sph_dir} is a run of case {summary['case']!r}, "
              f"not {case.name!r}", file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run = f"SPH ({summary['status']}, t = {summary['t_reached']:g} µs)"
    entries = [
        (figures.fig2_pressure(history, out / "fig2_pressure.png", fem),
         f"Fig. 2: pressure at p2, p21, p63 in layers 1 (red), 8 (green), 12 (blue), 0–3 µs; {run}"),
        (figures.fig3_radial_velocity_short(history, out / "fig3_radial_velocity.png", fem),
         f"Fig. 3: radial velocity of bottom-layer probes p1, p2, p8, p21, p39, p63, 0–3 µs; {run}"),
        (figures.fig7_radial_velocity_long(history, out / "fig7_radial_velocity_long.png"),
         f"Fig. 7: radial velocity of the same probes over the whole run; {run}"),
    ]
    paths, renderer = render_deformation(snapshots, out)
    times = ", ".join(f"{t:g}" for t, _ in snapshots)
    for path in paths[:-1]:
        entries.append((path, f"Fig. 6 frame: SPH particles coloured by speed ({renderer})"))
    if paths:
        entries.append((paths[-1], f"Fig. 6: deformation at t = {times} µs ({renderer})"))
    listing = {"case": case.name, "sph": str(sph_dir), "fig6_renderer": renderer,
               "figures": [{"file": Path(p).name, "caption": c} for p, c in entries]}
    (out / "figures.json").write_text(json.dumps(listing, indent=2, ensure_ascii=False) + "\n")
    print(f"wrote {len(entries)} figures to {out} (Fig. 6 by {renderer})")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comparisons",
                                     description="Compare run records; rebuild the paper's figures.")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("report", help="write the paper's figures from run records")
    rep.add_argument("--case", required=True, help="case file (TOML)")
    rep.add_argument("--sph", action="append", required=True, metavar="DIR",
                     help="SPH run record (repeatable; the first is plotted)")
    rep.add_argument("--fem", metavar="DIR", help="FEM run record (dashed in Figs. 2 and 3)")
    rep.add_argument("--out", required=True, metavar="DIR", help="output directory")
    rep.set_defaults(func=report)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (RecordError, CaseError) as exc:
        print(f"python -m comparisons: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

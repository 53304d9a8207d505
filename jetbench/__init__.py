"""The `jetbench` command (a console entry point over the packages' own commands) and the
bundled case files, so an installed copy runs from any directory:
`jetbench run sph paper --out D`, `jetbench report ...`, `jetbench study ...`.

For a script, one reader of run records:

    import jetbench
    run = jetbench.read_run("runs/paper/sph")
    run.history["p8.ur"]            # a pandas DataFrame; run.history.attrs["units"]["p8.ur"] == "cm"
    run.summary["status"], run.snapshots[-1]     # the summary, and [(t in µs, VTU path)]
"""
from __future__ import annotations

import dataclasses
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """One run record as `read_run` gives it (design §3)."""
    path: Path
    summary: dict
    history: "object"            # pandas.DataFrame, with .attrs["units"] = {column: unit}
    snapshots: list              # [(t µs, Path of the VTU)], in time order


def read_run(path) -> RunRecord:
    """The record at `path`, checked as the comparisons check it (a finished run's history in
    full, impact/reading.py); RecordError (a ValueError) naming what is wrong otherwise. The
    history's units (summary `column_units`, or the contract's for a record written before
    them) are in `history.attrs["units"]`, the case's in `summary["resolved_case"]["units"]`."""
    from impact.contract import FINISHED_STATUSES, column_units
    from impact.reading import read_history, read_snapshots, read_summary

    path = Path(path)
    summary = read_summary(path)
    history = read_history(path, summary if summary["status"] in FINISHED_STATUSES else None)
    history.attrs["units"] = summary.get("column_units") or column_units(history.columns)
    return RunRecord(path=path, summary=summary, history=history, snapshots=read_snapshots(path))

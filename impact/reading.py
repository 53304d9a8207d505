"""Reading run records, and checking them as the comparisons need them (design §3): the
summary, the history (every contract column, finite, in time order, to t_reached), the
snapshots its pvd lists, and a checkpoint's arrays against what a solver expects."""
from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from .contract import (CHECKPOINT, RECORD_FORMAT, STATUSES, SUMMARY_KEYS, SUMMARY_TYPES, UNDEFINED_ALLOWED,
                       RecordError, required_columns)
from .schedule import TIME_EPS


def read_checkpoint(run_dir) -> dict:
    """The state saved in a record (NumPy arrays; nothing is unpickled). A file that is not
    a whole, readable .npz (truncated, bit-flipped, foreign) is a RecordError naming it."""
    path = Path(run_dir) / CHECKPOINT
    if not path.is_file():
        raise RecordError(f"{run_dir}: no {CHECKPOINT}; this interrupted record cannot be resumed")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:   # zipfile.BadZipFile (CRC), ValueError, OSError, EOFError, MemoryError…
        raise RecordError(f"{path}: damaged or foreign checkpoint ({exc.__class__.__name__}: {exc}); "
                          "the record was left as it is") from None


@dataclasses.dataclass(frozen=True)
class StateField:
    """What one checkpoint entry must be: its dtype kinds ("f" float, "i" integer, "b" bool),
    its shape (None for a length that is not fixed), and for integers the half-open range
    [low, high) of its values (indices into other arrays: a wrong one would be read out of
    bounds by a compiled kernel). Float arrays must be finite, and with `positive` > 0 (a mass, a
    density, a smoothing length, a time step: the state's invariants)."""
    kinds: str
    shape: tuple = ()
    low: int | None = None
    high: int | None = None
    positive: bool = False


_KIND_WORDS = {"f": "float", "i": "integer", "b": "bool"}


def check_state(st: dict, fields: dict, where) -> None:
    """RecordError naming the first entry of the checkpoint `st` that is missing, of another
    dtype or shape, not finite or out of its range (`fields`: name → StateField)."""
    missing = [k for k in fields if k not in st]
    if missing:
        raise RecordError(f"{where}: damaged or foreign checkpoint: no {', '.join(map(repr, missing))}; "
                          "the record was left as it is")
    for key, f in fields.items():
        a = st[key]
        bad = None
        kind = "i" if a.dtype.kind == "u" else a.dtype.kind
        if kind not in f.kinds:
            bad = f"dtype {a.dtype}, expected {' or '.join(_KIND_WORDS[k] for k in f.kinds)}"
        elif a.ndim != len(f.shape) or any(w is not None and w != n for w, n in zip(f.shape, a.shape)):
            want = "(" + ", ".join("any" if w is None else str(w) for w in f.shape) + ("," if len(f.shape) == 1 else "") + ")"
            bad = f"shape {a.shape}, expected {want}"
        elif kind == "f" and not np.isfinite(a).all():
            bad = "values that are not finite"
        elif kind == "f" and f.positive and a.size and a.min() <= 0:
            bad = f"a value {float(a.min())!r}, expected > 0"
        elif kind == "i" and a.size and ((f.low is not None and a.min() < f.low) or (f.high is not None and a.max() >= f.high)):
            bad = f"values in [{a.min()}, {a.max()}], expected [{f.low}, {f.high})"
        if bad:
            raise RecordError(f"{where}: damaged or foreign checkpoint: {key!r} has {bad}; the record was left as it is")


def read_history_rows(run_dir):
    """(columns, rows) of history.csv exactly as written (repr of floats), or None if empty."""
    path = Path(run_dir) / "history.csv"
    if not path.is_file():
        raise RecordError(f"{run_dir}: no history.csv")
    try:
        with open(path, newline="") as fh:
            text = fh.read()
        if text and not text.endswith("\n"):
            raise RecordError(f"{path}: damaged history: its last line is cut off (no line end); the record was "
                              "left as it is")
        lines = list(csv.reader(io.StringIO(text, newline="")))
        columns = lines[0]
        rows = [[float(v) for v in line] for line in lines[1:]]
    except (IndexError, ValueError, csv.Error, UnicodeDecodeError) as exc:
        raise RecordError(f"{path}: damaged history ({exc})") from None
    if any(len(r) != len(columns) for r in rows):
        raise RecordError(f"{path}: damaged history (rows of unequal length)")
    if len(set(columns)) != len(columns) or not all(columns):
        raise RecordError(f"{path}: damaged history: an empty or repeated column name in its header; the record "
                          "was left as it is")
    # What a resumed run would carry into its record: non-finite values only where the contract
    # allows them (UNDEFINED_ALLOWED), and a time that increases from row to row (a duplicated or
    # swapped row would be published as part of a complete record).
    may_be_nan = [bool(UNDEFINED_ALLOWED.fullmatch(c)) for c in columns]
    t_col = columns.index("t") if "t" in columns else 0
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            if not math.isfinite(v) and not (math.isnan(v) and may_be_nan[j]):
                raise RecordError(f"{path}: damaged history: {columns[j]} is {v!r} at data row {i + 1}; "
                                  "the record was left as it is")
        if i and not row[t_col] > rows[i - 1][t_col]:
            raise RecordError(f"{path}: damaged history: time does not increase at data row {i + 1} (t = "
                              f"{row[t_col]!r} after {rows[i - 1][t_col]!r}); the record was left as it is")
    return (columns, rows) if rows else None


def read_summary(run_dir) -> dict:
    run_dir = Path(run_dir)
    path = run_dir / "summary.json"
    if not path.is_file():
        raise RecordError(f"{run_dir}: not a run record (no summary.json)")
    try:
        summary = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RecordError(f"{path}: damaged summary ({exc})") from None
    if not isinstance(summary, dict):
        raise RecordError(f"{path}: summary is not a JSON object")
    missing = [k for k in SUMMARY_KEYS if k not in summary]
    if missing:
        raise RecordError(f"{path}: not a run record summary (missing {', '.join(missing)})")
    if summary.get("format") != RECORD_FORMAT:
        raise RecordError(f"{path}: record format {summary.get('format')!r}; this program reads {RECORD_FORMAT!r}")
    if summary["status"] not in STATUSES:
        raise RecordError(f"{path}: status {summary['status']!r} not one of {STATUSES}")
    if summary["method"] not in ("sph", "fem"):
        raise RecordError(f"{path}: method {summary['method']!r}; allowed: 'sph' or 'fem'")
    bad = next((k for k, ok in SUMMARY_TYPES.items() if k in summary and not ok(summary[k])), None)
    if bad is not None:
        raise RecordError(f"{path}: damaged summary: {bad!r} is {_short(summary[bad])}; not what its writer writes "
                          "(contract.py SUMMARY_TYPES)")
    return summary


def run_end(summary: dict, method: str) -> tuple[float, list] | None:
    """(t_end, the case's snapshot times) a record was run for (summary `t_end` and
    `resolved_case`), or None where it does not say (written by an older version): what a
    resume continues to (impact/cli.py: record_end, impact/records.py)."""
    t_end = summary.get("t_end")
    snapshots = ((summary.get("resolved_case") or {}).get("values") or {}).get(f"{method}.snapshots")
    if isinstance(t_end, (int, float)) and not isinstance(t_end, bool) and isinstance(snapshots, list):
        return float(t_end), snapshots
    return None


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def read_history(run_dir, summary: dict | None = None):
    """history.csv as a pandas DataFrame (all columns float).

    With `summary` (the record's own), the history is validated as the comparisons need it,
    and any violation is a RecordError naming the record and the row: it ends with a whole
    line, has rows, every column `required_columns` names, finite values (NaN only where
    UNDEFINED_ALLOWED says), strictly increasing times, reaches the summary's t_reached, and
    holds as many rows as its own cadence writes (`history_rows_expected`: none lost or added)."""
    import pandas as pd

    path = Path(run_dir) / "history.csv"
    if not path.is_file():
        raise RecordError(f"{run_dir}: no history.csv")
    try:
        frame = pd.read_csv(path, dtype=np.float64)
    except Exception as exc:
        raise RecordError(f"{path}: damaged history ({exc.__class__.__name__}: {exc})") from None
    if len(frame.columns) == 0 or frame.columns[0] != "t":
        raise RecordError(f"{path}: first column must be 't'")
    if summary is not None:
        _check_history(path, frame, summary)
    return frame


def _history_every(summary: dict) -> int | None:
    values = (summary.get("resolved_case") or {}).get("values") or {}
    every = values.get(f"{summary.get('method')}.history_every")
    return every if isinstance(every, int) and every > 0 else None


def history_rows_expected(summary: dict) -> tuple[int, int] | None:
    """(fewest, most) history rows a record's own cadence writes (the solvers' loops: the row of
    step 0, every `history_every`-th step, each snapshot step and the last): exactly steps + 1
    for a row every step. None where the summary does not say its cadence."""
    every, steps = _history_every(summary), summary.get("steps")
    if every is None or not isinstance(steps, int) or steps < 0:
        return None
    if every == 1:
        return steps + 1, steps + 1
    snapshots = len(summary.get("snapshot_times") or [])
    return steps // every + 1, min(steps + 1, steps // every + 2 + snapshots)


def _check_history(path: Path, frame, summary: dict):
    def row_of(i):
        return f"data row {i + 1} (line {i + 2}, t = {float(frame['t'].iloc[i])!r})"

    with open(path, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() > 0:
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) != b"\n":
                raise RecordError(f"{path}: damaged history: its last line is cut off (no line end)")
    if len(frame) == 0:
        raise RecordError(f"{path}: damaged history: a header and no rows")
    missing = [c for c in required_columns(summary) if c not in frame.columns]
    if missing:
        raise RecordError(f"{path}: history lacks the column(s) {', '.join(missing)} that the record contract "
                          "requires and the comparisons read")
    values = frame.to_numpy()
    bad = ~np.isfinite(values)
    if bad.any():
        may_be_nan = np.array([bool(UNDEFINED_ALLOWED.fullmatch(c)) for c in frame.columns])
        bad &= ~(np.isnan(values) & may_be_nan[None, :])
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise RecordError(f"{path}: damaged history: {frame.columns[j]} is {float(values[i, j])!r} (empty, cut or not "
                          f"finite) at {row_of(i)}")
    t = frame["t"].to_numpy()
    steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise RecordError(f"{path}: damaged history: time does not increase at {row_of(i)} (previous row "
                          f"t = {float(t[i - 1])!r})")
    reached = float(summary.get("t_reached", 0.0))
    if t[-1] < reached - TIME_EPS * max(1.0, abs(reached)):
        raise RecordError(f"{path}: damaged history: it ends at t = {float(t[-1])!r} us, before the t_reached = "
                          f"{reached!r} us of its summary (rows lost); a comparison would judge part of the run")
    if t[-1] > reached + TIME_EPS * max(1.0, abs(reached)):
        raise RecordError(f"{path}: damaged history: it ends at t = {float(t[-1])!r} us, after the t_reached = "
                          f"{reached!r} us of its summary (rows added)")
    expected = history_rows_expected(summary)
    if expected is not None and not expected[0] <= len(frame) <= expected[1]:
        lo, hi = expected
        raise RecordError(f"{path}: damaged history: {len(frame)} rows where its cadence asks "
                          + (f"{lo}" if lo == hi else f"{lo} to {hi}")
                          + f" ({summary['steps']} steps, a row every {_history_every(summary)} and at the "
                          "snapshots and the end): rows are missing or added")


def meridian_axes(points) -> tuple[int, int]:
    """The columns (r, z) of an axisymmetric snapshot's points (the FEM's, the r–z SPH's):
    (0, 2), r along x and the axis along z as every snapshot is written (design §3), or (0, 1)
    for a record written before that, which held (r, z, 0)."""
    points = np.asarray(points)
    legacy = points.size and not np.any(points[:, 2]) and np.any(points[:, 1])
    return (0, 1) if legacy else (0, 2)


def read_vtu(path):
    """One snapshot (meshio.Mesh). A file meshio cannot read whole (cut, damaged, foreign) is a
    RecordError naming it, so a report stops with one line before it writes anything (meshio's
    own complaint, which it prints before calling sys.exit, is folded into that line)."""
    import contextlib
    import io

    import meshio

    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
            return meshio.read(path)
    except (Exception, SystemExit) as exc:   # ReadError, ParseError, EOFError…, and meshio's sys.exit(1)
        why = " ".join(said.getvalue().split()) or (str(exc).splitlines() or [""])[0]
        raise RecordError(f"{path}: damaged snapshot ({exc.__class__.__name__}"
                          + (f": {why[:200]}" if why else "") + ")") from None


def read_snapshots(run_dir) -> list[tuple[float, Path]]:
    """(time, VTU path) of each snapshot, from the .pvd collection."""
    import xml.etree.ElementTree as ET

    pvd = Path(run_dir) / "snapshots" / "snapshots.pvd"
    if not pvd.is_file():
        raise RecordError(f"{run_dir}: no snapshots/snapshots.pvd")
    try:
        root = ET.parse(pvd).getroot()
    except ET.ParseError as exc:
        raise RecordError(f"{pvd}: damaged collection ({exc})") from None
    try:
        return [(float(ds.get("timestep")), pvd.parent / ds.get("file")) for ds in root.iter("DataSet")]
    except (TypeError, ValueError) as exc:
        raise RecordError(f"{pvd}: damaged collection (a DataSet without a time or a file: {exc})") from None


def check_snapshots(run_dir) -> list[tuple[float, Path]]:
    """read_snapshots, and RecordError naming the first listed file that is missing."""
    snapshots = read_snapshots(run_dir)
    for t, path in snapshots:
        if not path.is_file():
            raise RecordError(f"{path}: the snapshot at t = {t:g} us listed in snapshots.pvd is missing")
    return snapshots

"""Run records, the contract between the solvers and the comparisons (design §3).

A run writes one directory atomically: everything goes into a hidden sibling
`.<name>.jetbench-partial-<pid>` and is renamed to `<name>` only when `summary.json` is
written, so a directory named like the run always holds a record (of any status), and its
summary carries the marker `format` = RECORD_FORMAT that says this program wrote it.
    summary.json   format, method, case, case_hash, status, message, t_reached, steps, wall_s,
                   n_particles or n_elements/n_nodes, code_version, versions (Python and the
                   numerical libraries, library_versions), units, probes, ...
    history.csv    t, then <probe>.<qty>, globals energy.*, wall.force, shape.*
    snapshots/     one VTU per snapshot time and snapshots.pvd
    checkpoint.npz the solver state to go on from: in an "interrupted" record, to `--resume`;
                   in a "complete" one, the top of the first step its end time shaped, to
                   extend it (`--resume --t-end LATER`, `FinalCheckpoint`)

What `--out` may name (`inspect_out`): nothing yet, an empty directory, or a record with the
marker. Anything else (a user's directory, a file, a link) is refused before anything is
moved or removed, and an existing record is replaced only on request (`overwrite`) or
continued (`resume`). The record already there stays in place, untouched, until the new one
is published over it (`replace_directory`), so it survives every way a run can end: an error,
a signal, SIGKILL, a full disk. A run may publish an "interrupted" record with a checkpoint
as it goes (`--checkpoint-every`); the final record replaces it.

The temporaries beside a record are named `.<name>.jetbench-<kind>-<pid>` (`temporary_name`), and
only names of exactly that form, of a process that is gone, are ever removed (or, for the
record being swapped out at the moment a run died, put back).
"""
from __future__ import annotations

import csv
import json
import math
import os
import shlex
import shutil
import socket
import sys
from datetime import datetime, timezone
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .contract import (CHECKPOINT, RECORD_FORMAT, SNAPSHOT_UNITS, STATUSES, RecordError, column_units,
                       required_columns)
from .out_dir import (RecordExists, RecordLock, describe_record, inspect_out, recover_temporaries, replace_directory,
                      temporary_name)
from .provenance import code_version, library_versions
from .reading import read_checkpoint, read_history_rows, read_snapshots, read_summary, run_end
from .schedule import TIME_EPS, continuation
from .case import hashed_values
from .units import RECORD_UNITS
def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def _clean_json(obj):
    """Non-finite floats become strings: JSON has no inf/NaN."""
    if isinstance(obj, dict):
        return {k: _clean_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean_json(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def command_line() -> str:
    """This process's command line as typed: `python -m PACKAGE …` for a module run."""
    argv = list(sys.argv)
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name.endswith(".__main__") and argv:
        argv[:1] = ["python", "-m", spec.name[: -len(".__main__")]]
    return shlex.join(argv)


def utc_now() -> str:
    """The time now, ISO 8601 in UTC to the second (a record's provenance)."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def environment_error(exc: OSError, out) -> str:
    """One line for a file-system failure while writing the record at `out`."""
    what = exc.strerror or exc.__class__.__name__
    where = f" ({exc.filename})" if exc.filename else ""
    return (f"cannot write the record at {out}: {what}{where}; the record that was there, if any, is as it was")


class RunRecordWriter:
    """Collects a run's history and snapshots; `finish` makes the record appear atomically.
    It holds the record's RecordLock from its creation to `finish` or `abandon`."""

    def __init__(self, out_dir, method: str, case_name: str, case_hash: str, resume: bool = False,
                 t_end: float | None = None, overwrite: bool = False, check_checkpoint=None, snapshots=None,
                 resolved_case: dict | None = None):
        """A new record at `out_dir`; with `resume`, one that goes on from the record there:
        an interrupted one, or a complete one extended to a later `t_end` (its history rows and
        snapshots up to its checkpoint are kept; `checkpoint_state` has the state to continue
        from, and `extending` says which). A record already at `out_dir` is replaced only with
        `overwrite` (RecordExists otherwise); it stays in place until the new one is published.
        `check_checkpoint(checkpoint, path)` raises RecordError unless the checkpoint to resume
        from is one of this run (`check_state`). `snapshots` (the case's snapshot times) and
        `resolved_case` (Case.to_dict) are this run's: a resume checks the record against them
        and rebuilds the snapshot times still to take (`pending_snapshots`)."""
        self.t_end = t_end
        self.case_snapshots, self.resolved_case = snapshots, resolved_case
        # Provenance (design §3): when, where and by which command; the messages go to log.txt.
        self.started_at, self.host, self.command = utc_now(), socket.gethostname(), command_line()
        self.log_lines: list[str] = []
        self.pending_snapshots: list[float] | None = None
        self.check_checkpoint = check_checkpoint
        self.extending = False
        self.out_dir = Path(out_dir).absolute()
        inspect_out(self.out_dir)          # refuse a user's directory before creating anything
        self.out_dir.parent.mkdir(parents=True, exist_ok=True)
        # Before anything is written: a second run into the same record stops here (exit 2).
        self.lock = RecordLock(self.out_dir)
        if self.lock.took_over:
            self.note(f"note: {self.lock.took_over}")
        try:
            self._open(method, case_name, case_hash, resume, overwrite)
        except BaseException:
            self.lock.release()
            raise

    def _open(self, method, case_name, case_hash, resume, overwrite):
        self.method, self.case_name, self.case_hash = method, case_name, case_hash
        self.columns: list[str] | None = None
        self.rows: list[list[float]] = []
        self.snapshots: list[tuple[float, str]] = []
        self.checkpoint_state: dict | None = None
        self.previous_wall_s = 0.0
        # The code that runs is the code loaded now: a checkout edited during a long run must
        # not turn its record "-dirty" (nor a dirty one clean) when the summary is written.
        self.code_version = code_version()
        recovered = recover_temporaries(self.out_dir)
        if recovered:
            self.note(f"note: {recovered}")
        existing = inspect_out(self.out_dir)     # again, under the lock
        if existing is not None and not resume and not overwrite:
            raise RecordExists(f"--out {self.out_dir} holds {describe_record(existing)}; nothing was changed; "
                               "--overwrite replaces it, --resume continues it (an interrupted record) or extends "
                               "it (--t-end LATER), or choose another --out")
        self.tmp_dir = temporary_name(self.out_dir, "partial")
        if resume:
            self._take_over_interrupted()
        else:
            (self.tmp_dir / "snapshots").mkdir(parents=True)

    def _take_over_interrupted(self):
        summary = read_summary(self.out_dir)
        where = str(self.out_dir)
        if summary["method"] != self.method:
            raise RecordError(f"{where}: a {summary['method']!r} record; cannot resume it with the {self.method!r} solver")
        reached = float(summary.get("t_reached", 0.0))
        if summary["status"] == "complete":
            if self.t_end is None or self.t_end <= reached + TIME_EPS:
                raise RecordError(f"{where}: status 'complete' at t = {reached:g} us; nothing is left to run. "
                                  f"--resume --t-end LATER (> {reached:g} us) extends it")
            if not (self.out_dir / CHECKPOINT).is_file():
                raise RecordError(f"{where}: a complete record without the checkpoint an extension starts from "
                                  "(written by an older version); run the case again to the later end time")
            self.extending = True
        elif summary["status"] != "interrupted":
            raise RecordError(f"{where}: status {summary['status']!r}; only an 'interrupted' record can be resumed, "
                              "or a 'complete' one extended (--resume --t-end LATER)")
        if summary["case_hash"] != self.case_hash:
            raise RecordError(f"{where}: made from another case or other settings (case_hash "
                              f"{summary['case_hash']} there, {self.case_hash} now"
                              f"{_case_differences(summary.get('resolved_case'), self.resolved_case, self.method)}); "
                              "resume with the same case file and options (the end time may differ); the record "
                              "was left as it is")
        st = self.checkpoint_state = read_checkpoint(self.out_dir)
        if self.check_checkpoint is not None:
            self.check_checkpoint(st, self.out_dir / CHECKPOINT)
        t_state = float(np.asarray(st.get("t", np.nan)))
        if not (math.isfinite(t_state) and 0.0 <= t_state <= reached + TIME_EPS * max(1.0, reached)):
            raise RecordError(f"{self.out_dir / CHECKPOINT}: damaged or foreign checkpoint: its time t = {t_state!r} us "
                              f"is outside the record's span [0, {reached:g}] us; the record was left as it is")
        self.previous_wall_s = float(summary.get("wall_s", 0.0))
        if isinstance(summary.get("started_at"), str):
            self.started_at = summary["started_at"]        # the first sitting's start
        log = self.out_dir / "log.txt"
        if log.is_file():
            self.log_lines = log.read_text(errors="replace").splitlines()
        history = read_history_rows(self.out_dir)
        self.columns, self.rows = history if history is not None else (None, [])
        self.snapshots = [(t, path.name) for t, path in read_snapshots(self.out_dir)]
        _check_resume_marks(self.out_dir, st, self.rows, self.snapshots, self.columns, summary)
        self.pending_snapshots = self._continuation(summary, st, t_state)
        shutil.copytree(self.out_dir, self.tmp_dir, ignore=shutil.ignore_patterns(CHECKPOINT))
        # The rows and snapshots written after the checkpoint's step top (an extension's
        # checkpoint is a few steps before the end) are written again by the resumed run.
        del self.rows[int(st["history_rows"]):]
        for _, name in self.snapshots[int(st["snapshot_count"]):]:
            (self.tmp_dir / "snapshots" / name).unlink(missing_ok=True)
        del self.snapshots[int(st["snapshot_count"]):]

    def _continuation(self, summary: dict, st: dict, t_state: float) -> list[float] | None:
        """The snapshot times still to take from the checkpoint `st` for this run's end and
        snapshots (schedule.continuation); RecordError where the record cannot go on as one
        run to this end."""
        if self.case_snapshots is None:
            return None
        where = self.out_dir
        end = run_end(summary, self.method)
        if end is None:
            raise RecordError(f"{where / 'summary.json'}: no end time or snapshot times of its run (written by an "
                              "older version); run the case again")
        old_end, old_snapshots = end
        flag = st.get("end_shaped")
        if flag is not None and (flag.shape != () or flag.dtype.kind not in "biu"):
            raise RecordError(f"{where / CHECKPOINT}: damaged or foreign checkpoint: 'end_shaped' is not one flag; "
                              "the record was left as it is")
        end_shaped = None if flag is None else bool(flag)
        taken = [t for t, _ in self.snapshots[:int(st["snapshot_count"])]]
        try:
            return continuation(t_state=t_state, old_end=old_end, old_snapshots=old_snapshots,
                                new_end=float(self.t_end), new_snapshots=self.case_snapshots, taken=taken,
                                end_shaped=end_shaped, extending=self.extending)
        except ValueError as exc:
            raise RecordError(f"{where}: a run to {old_end:g} us cannot go on as one to {self.t_end:g} us: {exc}; "
                              "the record was left as it is") from None

    def note(self, text: str, echo: bool = True):
        """A message of the run: on stderr (unless `echo` is False) and, with its time, in the
        record's log.txt."""
        if echo:
            print(text, file=sys.stderr)
        self.log_lines.append(f"{utc_now()} {text}")

    def resume_marks(self) -> dict:
        """What a checkpoint taken now adds to the solver's state: how many history rows and
        snapshots the record holds at this step top (checked, and trimmed to, on resume)."""
        return {"history_rows": len(self.rows), "snapshot_count": len(self.snapshots)}

    def add_history(self, row: dict):
        if self.columns is None:
            self.columns = list(row)
            if self.columns[0] != "t":
                raise ValueError("the first history column must be 't'")
        elif len(row) != len(self.columns) or any(c not in row for c in self.columns):
            # A resumed record's header (read from it) is not the one this run writes.
            raise RecordError(f"{self.out_dir / 'history.csv'}: its columns are not the ones this run writes "
                              f"({', '.join(sorted(set(self.columns) ^ set(row))[:3])} differ); the record was left "
                              "as it is")
        self.rows.append([row[c] for c in self.columns])

    def add_snapshot(self, t: float, points: np.ndarray, point_data: dict, cells=None, cell_data=None):
        """One VTU at time t; `cells` is meshio's cell list (default: one vertex per point)."""
        import meshio

        points = np.asarray(points, dtype=np.float64)
        if cells is None:
            cells = [("vertex", np.arange(len(points), dtype=np.int64)[:, None])]
        name = f"snapshot_{len(self.snapshots):03d}.vtu"
        mesh = meshio.Mesh(points, cells, point_data={k: np.asarray(v) for k, v in point_data.items()},
                           cell_data=cell_data)
        path = self.tmp_dir / "snapshots" / name
        meshio.write(path, mesh, binary=True)
        _add_field_data(path, t, [*point_data, *(cell_data or {})])
        self.snapshots.append((t, name))

    def _write_pvd(self, directory: Path):
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
                 '  <Collection>']
        for t, name in self.snapshots:
            lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(name)}/>')
        lines += ['  </Collection>', '</VTKFile>', '']
        (directory / "snapshots" / "snapshots.pvd").write_text("\n".join(lines))

    def _write_history(self, directory: Path):
        with open(directory / "history.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.columns or ["t"])
            for row in self.rows:
                writer.writerow([repr(float(v)) for v in row])

    def _write_summary(self, directory: Path, status, message, t_reached, steps, wall_s, extra):
        summary = {"format": RECORD_FORMAT, "method": self.method, "case": self.case_name,
                   "case_hash": self.case_hash,
                   "status": status, "message": message, "t_reached": float(t_reached),
                   "steps": int(steps), "wall_s": float(self.previous_wall_s + wall_s),
                   "code_version": self.code_version, "versions": library_versions(), "units": RECORD_UNITS,
                   "snapshot_times": [t for t, _ in self.snapshots]}
        # Every record says the end and the case it was run for, a periodic checkpoint's too:
        # what --resume alone continues to (impact/cli.py: record_end, schedule.continuation).
        if self.t_end is not None:
            summary["t_end"] = self.t_end
        if self.resolved_case is not None:
            summary["resolved_case"] = self.resolved_case
        if self.columns:
            summary["column_units"] = column_units(self.columns)
        summary["snapshot_units"] = {"TIME": "us", **SNAPSHOT_UNITS}
        summary.update({"started_at": self.started_at, "ended_at": utc_now(), "host": self.host,
                        "command": self.command})
        summary.update(extra)
        text = json.dumps(_clean_json(summary), indent=2, default=_json_default)
        with open(directory / "summary.json", "w") as fh:
            fh.write(text + "\n")
            fh.flush()
            os.fsync(fh.fileno())    # a full disk shows here, before the rename publishes it

    def _publish(self, directory: Path, status, message, t_reached, steps, wall_s, state, extra):
        """Complete `directory` as a record (with the checkpoint `state` unless None: a dict
        of arrays, or the path of one already saved in it) and rename it to the record's name."""
        self._write_history(directory)
        self._write_pvd(directory)
        (directory / "log.txt").write_text("\n".join(self.log_lines + [f"{utc_now()} {status}: {message}"]) + "\n")
        if isinstance(state, Path):
            os.replace(state, directory / CHECKPOINT)
        elif state is not None:
            _save_checkpoint(directory / CHECKPOINT, state)
        for left in directory.glob(FinalCheckpoint.PREFIX + "*"):
            left.unlink()
        if state is not None:
            extra = dict(extra, checkpoint=CHECKPOINT)
        self._write_summary(directory, status, message, t_reached, steps, wall_s, extra)
        replace_directory(directory, self.out_dir)

    def checkpoint(self, message: str, t_reached: float, steps: int, wall_s: float, state: dict, **extra):
        """Publish an "interrupted" record of the run so far, with `state` (arrays and numbers,
        saved without pickling) to resume from; the run itself goes on."""
        stage = temporary_name(self.out_dir, "checkpoint")
        if stage.exists():
            shutil.rmtree(stage)
        try:
            shutil.copytree(self.tmp_dir, stage, ignore=shutil.ignore_patterns(FinalCheckpoint.PREFIX + "*"))
            self._publish(stage, "interrupted", message, t_reached, steps, wall_s, state, extra)
        finally:
            shutil.rmtree(stage, ignore_errors=True)    # gone when published; else a half-written stage

    def finish(self, status: str, message: str, t_reached: float, steps: int, wall_s: float,
               checkpoint_state: dict | None = None, **extra) -> Path:
        """Publish the record; an "interrupted" one may carry the state to resume from. If
        publishing fails (a full disk), the work directory is dropped, the record that was
        there stays as it was, and the OSError propagates."""
        if status not in STATUSES:
            raise ValueError(f"status {status!r} not in {STATUSES}")
        try:
            self._publish(self.tmp_dir, status, message, t_reached, steps, wall_s, checkpoint_state, extra)
        finally:
            shutil.rmtree(self.tmp_dir, ignore_errors=True)    # gone when published
            self.lock.release()
        return self.out_dir

    def abandon(self):
        """Drop the work directory (a run ended by an unexpected error, with no record to
        publish); the record at `out_dir`, if any, was never touched."""
        shutil.rmtree(self.tmp_dir, ignore_errors=True)
        self.lock.release()


def _add_field_data(path: Path, t: float, fields):
    """Write TIME (µs) and the unit of each field and of the points into the VTU's FieldData
    (meshio writes none): ParaView and pyvista show them with the mesh, meshio reads TIME back.
    A unit is a FieldData entry named "unit of FIELD: UNIT" holding 1.0, as VTK's XML string
    arrays are not read by meshio."""
    names = [("TIME", t), ("unit of TIME: us", 1.0)]
    names += [(f"unit of {f}: {SNAPSHOT_UNITS[f]}", 1.0) for f in ("points", *dict.fromkeys(fields))]
    block = "<FieldData>\n" + "".join(
        f'<DataArray type="Float64" Name={quoteattr(n)} NumberOfTuples="1" format="ascii">{v!r}</DataArray>\n'
        for n, v in names) + "</FieldData>\n"
    text = path.read_bytes()
    at = text.index(b"<UnstructuredGrid>\n") + len(b"<UnstructuredGrid>\n")
    path.write_bytes(text[:at] + block.encode() + text[at:])


def _case_differences(old: dict | None, new: dict | None, method: str, shown: int = 4) -> str:
    """The text `; KEY: OLD there, NEW now, ...` naming the resolved values (and probes) in
    which two cases (Case.to_dict) differ, as far as they enter `method`'s case hash
    (case.hashed_values); empty where the record's is unknown."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return ""
    a, b = (hashed_values(d.get("values") or {}, method) for d in (old, new))
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    parts = [f"{k}: {a.get(k, 'absent')!r} there, {b.get(k, 'absent')!r} now" for k in keys[:shown]]
    if len(keys) > shown:
        parts.append(f"and {len(keys) - shown} more")
    if old.get("probes") != new.get("probes"):
        parts.append("the probes differ")
    return "; " + ", ".join(parts) if parts else ""


def _check_resume_marks(out_dir, st, rows, snapshots, columns=None, summary=None):
    """A checkpoint's history_rows and snapshot_count against what the record holds: a record
    that lost history rows or snapshots cannot be resumed without a gap; an interrupted one
    holds exactly the rows its checkpoint counted (rows added after it would be dropped
    unseen), ending at its t_reached; and the history has every column the contract requires."""
    where = Path(out_dir)
    for key in ("history_rows", "snapshot_count"):
        if key not in st or st[key].shape != () or st[key].dtype.kind not in "iu" or int(st[key]) < 0:
            raise RecordError(f"{where / CHECKPOINT}: damaged or foreign checkpoint (no count {key!r}; written by "
                              "an older version?); run the case again")
    if summary is not None and columns is not None:
        missing = [c for c in required_columns(summary) if c not in columns]
        if missing:
            raise RecordError(f"{where / 'history.csv'}: lacks the column(s) {', '.join(missing[:3])} its run writes; "
                              "the record was left as it is")
    if summary is not None and summary.get("status") == "interrupted" and "history_rows" in st \
            and len(rows) > int(st["history_rows"]):
        raise RecordError(f"{where / 'history.csv'}: {len(rows)} rows, but its checkpoint was taken after "
                          f"{int(st['history_rows'])}: rows were added; the record was left as it is")
    if summary is not None and rows and columns is not None and columns[0] != "t":
        raise RecordError(f"{where / 'history.csv'}: its first column is {columns[0]!r}, not 't'; the record was left "
                          "as it is")
    reached = float(summary["t_reached"]) if summary is not None else None
    if reached is not None and rows and rows[-1][0] > reached + TIME_EPS * max(1.0, reached):
        raise RecordError(f"{where / 'history.csv'}: ends at t = {rows[-1][0]!r} us, after the record's t_reached = "
                          f"{reached!r} us: rows were added; the record was left as it is")
    if len(rows) < int(st["history_rows"]):
        raise RecordError(f"{where / 'history.csv'}: {len(rows)} rows, but the checkpoint at step {int(st['step'])} "
                          f"was taken after {int(st['history_rows'])}; the history lost rows, and resuming would "
                          "leave a gap; run the case again")
    if len(snapshots) < int(st["snapshot_count"]):
        raise RecordError(f"{where / 'snapshots'}: {len(snapshots)} snapshots listed, but the checkpoint was taken "
                          f"after {int(st['snapshot_count'])}; run the case again")
    for t, name in snapshots[:int(st["snapshot_count"])]:
        if not (where / "snapshots" / name).is_file():
            raise RecordError(f"{where / 'snapshots' / name}: the snapshot at t = {t:g} us is missing; run the case again")


def _save_checkpoint(path: Path, state: dict):
    arrays = {k: np.asarray(v) for k, v in state.items()}
    odd = [k for k, a in arrays.items() if a.dtype == object]
    if odd:
        raise TypeError(f"checkpoint state {odd} is not plain numbers or arrays")
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


class FinalCheckpoint:
    """The checkpoint a complete record keeps, so that it can be extended (design §3): the
    state at the top of the first step the end time shapes (`OutputTimes.shaped_by_end`).

    Which step that is becomes known only inside the step, once its Δt is, and by then the
    step has replaced some arrays of its top state. So near the end each step top is saved
    into the record's work directory (`at_step_top`), and the step the end shapes keeps the
    last one saved (`keep`, before it changes any array of its top state in place). Saved
    at once, the state is neither copied nor held by the loop: the arrays a step replaces
    (a rebuilt neighbour list above all) are freed as they would be without it."""

    PREFIX = ".final-"          # work-directory files, never part of a published record
    # A stable step does not grow eightfold from one step to the next, so a step top more
    # than 8 previous Δt before the end is not the one.
    STEPS_AHEAD = 8.0

    def __init__(self, writer: "RunRecordWriter", t_end: float):
        self.t_end = t_end
        self.top = writer.tmp_dir / (self.PREFIX + "top.npz")
        self.kept_path = writer.tmp_dir / (self.PREFIX + "kept.npz")
        self.saved = False      # `top` holds the state at the top of the step now running
        self.kept = False

    def at_step_top(self, t: float, dt_prev: float, state):
        """Called at the top of every step; `state()` gives the state there as a dict of
        arrays and numbers, or None where the state is not yet whole."""
        self.saved = False
        if self.kept or t + self.STEPS_AHEAD * dt_prev < self.t_end:
            return
        st = state()
        if st is not None:
            _save_checkpoint(self.top, st)
            self.saved = True

    def keep(self):
        """The step now running is shaped by the end time: its top is the checkpoint."""
        if self.saved and not self.kept:
            os.replace(self.top, self.kept_path)
            self.kept = True

    def state(self) -> Path | None:
        """The kept checkpoint, for `RunRecordWriter.finish(checkpoint_state=...)`."""
        return self.kept_path if self.kept else None



"""Run records, the contract between the solvers and the comparisons (SPEC §3).

A run writes one directory atomically: everything goes into a hidden sibling
`.<name>.partial-<pid>` and is renamed to `<name>` only when `summary.json` is written,
so a directory named like the run always holds a finished record (of any status).
    summary.json   method, case, case_hash, status, message, t_reached, steps, wall_s,
                   n_particles or n_elements/n_nodes, code_version, units, probes, ...
    history.csv    t, then <probe>.<qty>, globals energy.*, wall.force, shape.*
    snapshots/     one VTU per snapshot time and snapshots.pvd
    checkpoint.npz the solver state to go on from: in an "interrupted" record, to `--resume`;
                   in a "complete" one, the top of the first step its end time shaped, to
                   extend it (`--resume --t-end LATER`, `FinalCheckpoint`)

While a run is going, no directory is named like it: a record of an earlier run there is moved
aside when the new run starts (and deleted when it ends), so a run killed outright leaves no
record that claims to be complete. A run may publish an "interrupted" record with a checkpoint
as it goes (`--checkpoint-every`); the final record replaces it.
"""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .schedule import TIME_EPS
from .units import RECORD_UNITS

STATUSES = ("complete", "element_inverted", "failed", "interrupted")
CHECKPOINT = "checkpoint.npz"
SUMMARY_KEYS = ("method", "case", "case_hash", "status", "message", "t_reached", "steps",
                "wall_s", "code_version", "units")
PROBE_QUANTITIES = ("p", "rho", "ur", "vr", "vz")


class RecordError(ValueError):
    """A directory that is not a readable run record."""


def code_version() -> str:
    """`git describe` of the source tree, "-dirty" when a tracked file outside reports/
    differs from it (the committed report is regenerated in place, and is not code), or
    "unknown" outside a git checkout."""
    here = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "describe", "--always", "--tags"], cwd=here,
                             capture_output=True, text=True, timeout=10)
        if out.returncode != 0 or not out.stdout.strip():
            return "unknown"
        changed = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", ".", ":(exclude)reports"], cwd=here,
                                 capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() + ("-dirty" if changed.returncode == 1 else "")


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


class RecordLocked(RecordError):
    """Another live process is writing the record."""


class RecordLock:
    """One writer per record: an exclusive lock on `.DIR.lock` beside the record DIR, held by
    the writing process for its whole run and naming it (pid, host, start time).

    The lock is an OS file lock (fcntl.flock), so it goes with its process however the
    process ends. A run that ends removes the file; one killed outright leaves it, with the
    name of its process, and the next run takes it over and says whose it was.
    """

    def __init__(self, out_dir: Path):
        import fcntl
        import socket

        self.path = out_dir.with_name(f".{out_dir.name}.lock")
        self.took_over = None
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _lock_holder(fd)
                os.close(fd)
                raise RecordLocked(f"{out_dir} is being written by another run ({holder}); wait for it to end "
                                   "or choose another --out") from None
            # The file may have been removed by a run that ended between our open and lock:
            # then this lock is on a file nobody else will see; take the lock again.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        previous = _lock_holder(fd, default=None)
        if previous is not None:
            self.took_over = f"took over the lock of {out_dir} left by a run that is gone ({previous})"
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                  "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}).encode(), 0)
        os.fsync(fd)
        self.fd = fd

    def release(self):
        """Remove the lock file and drop the lock (at the end of the run)."""
        if self.fd is None:
            return
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(self.fd)     # closing the descriptor drops the flock
        self.fd = None


def _lock_holder(fd, default="holder unknown"):
    """'pid N on host H since T' from a lock file's text, or `default` when it names nobody."""
    try:
        text = os.pread(fd, 4096, 0).decode()
        holder = json.loads(text)
        return f"pid {holder['pid']} on host {holder['host']} since {holder['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return default


class RunRecordWriter:
    """Collects a run's history and snapshots; `finish` makes the record appear atomically.
    It holds the record's RecordLock from its creation to `finish` or `abandon`."""

    def __init__(self, out_dir, method: str, case_name: str, case_hash: str, resume: bool = False,
                 t_end: float | None = None):
        """A new record at `out_dir`; with `resume`, one that goes on from the record there:
        an interrupted one, or a complete one extended to a later `t_end` (its history rows and
        snapshots up to its checkpoint are kept; `checkpoint_state` has the state to continue
        from, and `extending` says which)."""
        self.t_end = t_end
        self.extending = False
        self.out_dir = Path(out_dir).resolve()
        self.out_dir.parent.mkdir(parents=True, exist_ok=True)
        # Before anything is written: a second run into the same record stops here (exit 2).
        self.lock = RecordLock(self.out_dir)
        if self.lock.took_over:
            print(f"note: {self.lock.took_over}", file=sys.stderr)
        try:
            self._open(method, case_name, case_hash, resume)
        except BaseException:
            self.lock.release()
            raise

    def _open(self, method, case_name, case_hash, resume):
        self.method, self.case_name, self.case_hash = method, case_name, case_hash
        self.columns: list[str] | None = None
        self.rows: list[list[float]] = []
        self.snapshots: list[tuple[float, str]] = []
        self.checkpoint_state: dict | None = None
        self.previous_wall_s = 0.0
        _remove_stale_partials(self.out_dir)
        self.tmp_dir = self.out_dir.with_name(f".{self.out_dir.name}.partial-{os.getpid()}")
        if self.tmp_dir.exists():
            shutil.rmtree(self.tmp_dir)
        if resume:
            self._take_over_interrupted()
        else:
            (self.tmp_dir / "snapshots").mkdir(parents=True)
        # No directory named like the run while it runs (see the module docstring).
        self.aside = None
        if self.out_dir.exists():
            self.aside = self.out_dir.with_name(f".{self.out_dir.name}.old-{os.getpid()}")
            os.replace(self.out_dir, self.aside)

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
                              f"{summary['case_hash']} there, {self.case_hash} now); resume with the same case "
                              f"file and options (the end time may differ)")
        self.checkpoint_state = read_checkpoint(self.out_dir)
        self.previous_wall_s = float(summary.get("wall_s", 0.0))
        history = read_history_rows(self.out_dir)
        self.columns, self.rows = history if history is not None else (None, [])
        self.snapshots = [(t, path.name) for t, path in read_snapshots(self.out_dir)]
        shutil.copytree(self.out_dir, self.tmp_dir, ignore=shutil.ignore_patterns(CHECKPOINT))
        # The rows and snapshots written after the checkpoint's step top (an extension's
        # checkpoint is a few steps before the end) are written again by the resumed run.
        st = self.checkpoint_state
        if "history_rows" in st:
            del self.rows[int(st["history_rows"]):]
        if "snapshot_count" in st:
            for _, name in self.snapshots[int(st["snapshot_count"]):]:
                (self.tmp_dir / "snapshots" / name).unlink(missing_ok=True)
            del self.snapshots[int(st["snapshot_count"]):]

    def add_history(self, row: dict):
        if self.columns is None:
            self.columns = list(row)
            if self.columns[0] != "t":
                raise ValueError("the first history column must be 't'")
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
        meshio.write(self.tmp_dir / "snapshots" / name, mesh, binary=True)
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
        summary = {"method": self.method, "case": self.case_name, "case_hash": self.case_hash,
                   "status": status, "message": message, "t_reached": float(t_reached),
                   "steps": int(steps), "wall_s": float(self.previous_wall_s + wall_s),
                   "code_version": code_version(), "units": RECORD_UNITS,
                   "snapshot_times": [t for t, _ in self.snapshots]}
        summary.update(extra)
        text = json.dumps(_clean_json(summary), indent=2, default=_json_default)
        (directory / "summary.json").write_text(text + "\n")

    def _replace_record(self, directory: Path):
        """Rename `directory` to the record's name, over whatever is there."""
        old = None
        if self.out_dir.exists():
            old = self.out_dir.with_name(f".{self.out_dir.name}.old-{os.getpid()}-swap")
            os.replace(self.out_dir, old)
        os.replace(directory, self.out_dir)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _publish(self, directory: Path, status, message, t_reached, steps, wall_s, state, extra):
        """Complete `directory` as a record (with the checkpoint `state` unless None: a dict
        of arrays, or the path of one already saved in it) and rename it to the record's name."""
        self._write_history(directory)
        self._write_pvd(directory)
        if isinstance(state, Path):
            os.replace(state, directory / CHECKPOINT)
        elif state is not None:
            _save_checkpoint(directory / CHECKPOINT, state)
        for left in directory.glob(FinalCheckpoint.PREFIX + "*"):
            left.unlink()
        if state is not None:
            extra = dict(extra, checkpoint=CHECKPOINT)
        self._write_summary(directory, status, message, t_reached, steps, wall_s, extra)
        self._replace_record(directory)

    def checkpoint(self, message: str, t_reached: float, steps: int, wall_s: float, state: dict, **extra):
        """Publish an "interrupted" record of the run so far, with `state` (arrays and numbers,
        saved without pickling) to resume from; the run itself goes on."""
        stage = self.out_dir.with_name(f".{self.out_dir.name}.checkpoint-{os.getpid()}")
        if stage.exists():
            shutil.rmtree(stage)
        shutil.copytree(self.tmp_dir, stage, ignore=shutil.ignore_patterns(FinalCheckpoint.PREFIX + "*"))
        self._publish(stage, "interrupted", message, t_reached, steps, wall_s, state, extra)

    def finish(self, status: str, message: str, t_reached: float, steps: int, wall_s: float,
               checkpoint_state: dict | None = None, **extra) -> Path:
        """Publish the record; an "interrupted" one may carry the state to resume from."""
        if status not in STATUSES:
            raise ValueError(f"status {status!r} not in {STATUSES}")
        try:
            self._publish(self.tmp_dir, status, message, t_reached, steps, wall_s, checkpoint_state, extra)
            if self.aside is not None:
                shutil.rmtree(self.aside, ignore_errors=True)
        finally:
            self.lock.release()
        return self.out_dir

    def abandon(self):
        """Drop the work directory (a run ended by an unexpected error, with no record to
        publish) and put back any earlier record that was moved aside."""
        shutil.rmtree(self.tmp_dir, ignore_errors=True)
        if self.aside is not None and not self.out_dir.exists():
            os.replace(self.aside, self.out_dir)
        self.lock.release()


def _save_checkpoint(path: Path, state: dict):
    arrays = {k: np.asarray(v) for k, v in state.items()}
    odd = [k for k, a in arrays.items() if a.dtype == object]
    if odd:
        raise TypeError(f"checkpoint state {odd} is not plain numbers or arrays")
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


class FinalCheckpoint:
    """The checkpoint a complete record keeps, so that it can be extended (SPEC §3): the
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


def _remove_stale_partials(out_dir: Path):
    """Work directories of runs into `out_dir` whose process is gone (killed outright)."""
    for path in out_dir.parent.glob(f".{out_dir.name}.*-*"):
        pid_text = path.name.rsplit("-", 1)[-1]
        if not pid_text.isdigit() or int(pid_text) == os.getpid():
            continue
        if not _process_alive(int(pid_text)):
            shutil.rmtree(path, ignore_errors=True)


def _process_alive(pid: int) -> bool:
    """Whether `pid` is a running process: a zombie (killed, not yet reaped by its parent)
    is not, though os.kill(pid, 0) still finds it."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state != "Z"


def read_checkpoint(run_dir) -> dict:
    """The state saved in an interrupted record (NumPy arrays; nothing is unpickled)."""
    path = Path(run_dir) / CHECKPOINT
    if not path.is_file():
        raise RecordError(f"{run_dir}: no {CHECKPOINT}; this interrupted record cannot be resumed")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, KeyError) as exc:
        raise RecordError(f"{path}: damaged or foreign checkpoint ({exc.__class__.__name__}: {exc})") from None


def read_history_rows(run_dir):
    """(columns, rows) of history.csv exactly as written (repr of floats), or None if empty."""
    path = Path(run_dir) / "history.csv"
    if not path.is_file():
        raise RecordError(f"{run_dir}: no history.csv")
    try:
        with open(path, newline="") as fh:
            lines = list(csv.reader(fh))
        columns = lines[0]
        rows = [[float(v) for v in line] for line in lines[1:]]
    except (IndexError, ValueError, csv.Error, UnicodeDecodeError) as exc:
        raise RecordError(f"{path}: damaged history ({exc})") from None
    if any(len(r) != len(columns) for r in rows):
        raise RecordError(f"{path}: damaged history (rows of unequal length)")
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
    if summary["status"] not in STATUSES:
        raise RecordError(f"{path}: status {summary['status']!r} not one of {STATUSES}")
    return summary


def read_history(run_dir):
    """history.csv as a pandas DataFrame (all columns float)."""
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
    return frame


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
    return [(float(ds.get("timestep")), pvd.parent / ds.get("file")) for ds in root.iter("DataSet")]

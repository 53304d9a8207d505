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
import dataclasses
import functools
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .contract import RECORD_FORMAT, STATUSES, SUMMARY_KEYS, UNDEFINED_ALLOWED, required_columns
from .schedule import TIME_EPS
from .units import RECORD_UNITS

CHECKPOINT = "checkpoint.npz"
# Temporaries beside a record DIR: `.DIR.jetbench-KIND-PID`; nothing else there is ours.
TEMPORARY_KINDS = ("partial", "checkpoint", "previous")


def temporary_name(out_dir: Path, kind: str, pid: int | None = None) -> Path:
    """The sibling of `out_dir` that a run of process `pid` (this one) uses as `kind`."""
    assert kind in TEMPORARY_KINDS
    return out_dir.with_name(f".{out_dir.name}.jetbench-{kind}-{os.getpid() if pid is None else pid}")


def _temporaries(out_dir: Path):
    """(path, kind, pid) of every sibling named exactly as `temporary_name` names them."""
    pattern = re.compile(rf"\.{re.escape(out_dir.name)}\.jetbench-({'|'.join(TEMPORARY_KINDS)})-([0-9]{{1,10}})")
    try:
        entries = list(out_dir.parent.iterdir())
    except FileNotFoundError:
        return []
    found = []
    for path in entries:
        m = pattern.fullmatch(path.name)
        if m:
            found.append((path, m.group(1), int(m.group(2))))
    return found


class RecordError(ValueError):
    """A directory that is not a readable run record."""


# The libraries a record's numbers depend on, kept in every summary ("versions").
RECORDED_LIBRARIES = ("numpy", "numba", "scipy", "scikit-fem", "pint")


def library_versions() -> dict:
    """{"python": ..., "numpy": ..., ...}: the interpreter and the numerical libraries that
    produce a record, as installed ("absent" for one that is not)."""
    import importlib.metadata
    import platform

    versions = {"python": platform.python_version()}
    for lib in RECORDED_LIBRARIES:
        try:
            versions[lib] = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            versions[lib] = "absent"
    return versions


def _package_checkout(root: Path) -> bool:
    """True when `root` (the folder holding impact/) is this project's own checkout: a git
    work tree's top whose pyproject.toml names the project jetbench. A venv or a wheel inside
    some other repository is not."""
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=root, capture_output=True, text=True,
                             timeout=10)
    except (OSError, subprocess.SubprocessError):
        return False
    if top.returncode != 0 or Path(top.stdout.strip()).resolve() != root:
        return False
    try:
        import tomllib
        project = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8")).get("project", {})
    except (OSError, ValueError):
        return False
    return project.get("name") == "jetbench"


@functools.lru_cache(maxsize=1)
def _package_version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("jetbench")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def code_version() -> str:
    """The package's version from its own metadata (pyproject.toml, as installed), and, only
    when the package's files are its own git checkout, "+g" and the commit, "-dirty" when a
    tracked file outside reports/ differs from it (the committed report is regenerated in
    place, and is not code): "0.1.0+g77b7e2d" in the checkout, "0.1.0" from a wheel."""
    version = _package_version()
    root = Path(__file__).resolve().parent.parent
    if not _package_checkout(root):
        return version
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=10)
        if out.returncode != 0 or not out.stdout.strip():
            return version
        changed = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", ".", ":(exclude)reports"], cwd=root,
                                 capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+g{out.stdout.strip()}" + ("-dirty" if changed.returncode == 1 else "")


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


class RecordExists(RecordError):
    """--out holds a record, and the run was asked neither to replace it nor to continue it."""


def environment_error(exc: OSError, out) -> str:
    """One line for a file-system failure while writing the record at `out`."""
    what = exc.strerror or exc.__class__.__name__
    where = f" ({exc.filename})" if exc.filename else ""
    return (f"cannot write the record at {out}: {what}{where}; the record that was there, if any, is as it was")


def describe_record(summary: dict) -> str:
    """'a complete sph record of case paper at t = 0.3 us', for messages."""
    return (f"a {summary.get('status')} {summary.get('method')} record of case {summary.get('case')!r} "
            f"at t = {float(summary.get('t_reached', 0.0)):g} us")


def inspect_out(out_dir: Path) -> dict | None:
    """What a run's `--out` names, before anything there is touched: None when it is absent or
    an empty directory (a new record goes there), the summary when it is a record this program
    wrote (RECORD_FORMAT); anything else is a RecordError naming what is there."""
    out_dir = Path(out_dir)
    allowed = "allowed: a new path, an empty directory, or a run record this program wrote"
    if out_dir.is_symlink():
        raise RecordError(f"--out {out_dir} is a symbolic link (to {os.readlink(out_dir)}); nothing was written; "
                          f"{allowed} (name the target itself)")
    if not out_dir.exists():
        return None
    if not out_dir.is_dir():
        raise RecordError(f"--out {out_dir} is a file, not a run record; nothing was written; {allowed}")
    entries = sorted(p.name for p in out_dir.iterdir())
    if not entries:
        return None
    summary_path = out_dir / "summary.json"
    summary = None
    if summary_path.is_file():
        try:
            summary = json.loads(summary_path.read_text())
        except (OSError, ValueError):
            summary = None
    if isinstance(summary, dict) and summary.get("format") == RECORD_FORMAT:
        return read_summary(out_dir)
    shown = ", ".join(entries[:5]) + (f" and {len(entries) - 5} more" if len(entries) > 5 else "")
    raise RecordError(f"--out {out_dir} is a directory that is not a run record (it holds {shown}); nothing "
                      f"was written or removed; {allowed}")


class RecordLock:
    """One writer per record: an exclusive lock on `.DIR.jetbench-lock` beside the record DIR, held by
    the writing process for its whole run and naming it (pid, host, start time).

    The lock is an OS file lock (fcntl.flock), so it goes with its process however the
    process ends. A run that ends removes the file; one killed outright leaves it, with the
    name of its process, and the next run takes it over and says whose it was.
    """

    def __init__(self, out_dir: Path):
        import fcntl
        import socket

        self.path = out_dir.with_name(f".{out_dir.name}.jetbench-lock")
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
                 t_end: float | None = None, overwrite: bool = False, check_checkpoint=None):
        """A new record at `out_dir`; with `resume`, one that goes on from the record there:
        an interrupted one, or a complete one extended to a later `t_end` (its history rows and
        snapshots up to its checkpoint are kept; `checkpoint_state` has the state to continue
        from, and `extending` says which). A record already at `out_dir` is replaced only with
        `overwrite` (RecordExists otherwise); it stays in place until the new one is published.
        `check_checkpoint(checkpoint, path)` raises RecordError unless the checkpoint to resume
        from is one of this run (`check_state`)."""
        self.t_end = t_end
        self.check_checkpoint = check_checkpoint
        self.extending = False
        self.out_dir = Path(out_dir).absolute()
        inspect_out(self.out_dir)          # refuse a user's directory before creating anything
        self.out_dir.parent.mkdir(parents=True, exist_ok=True)
        # Before anything is written: a second run into the same record stops here (exit 2).
        self.lock = RecordLock(self.out_dir)
        if self.lock.took_over:
            print(f"note: {self.lock.took_over}", file=sys.stderr)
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
        recovered = recover_temporaries(self.out_dir)
        if recovered:
            print(f"note: {recovered}", file=sys.stderr)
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
                              f"{summary['case_hash']} there, {self.case_hash} now); resume with the same case "
                              f"file and options (the end time may differ)")
        st = self.checkpoint_state = read_checkpoint(self.out_dir)
        if self.check_checkpoint is not None:
            self.check_checkpoint(st, self.out_dir / CHECKPOINT)
        self.previous_wall_s = float(summary.get("wall_s", 0.0))
        history = read_history_rows(self.out_dir)
        self.columns, self.rows = history if history is not None else (None, [])
        self.snapshots = [(t, path.name) for t, path in read_snapshots(self.out_dir)]
        _check_resume_marks(self.out_dir, st, self.rows, self.snapshots)
        shutil.copytree(self.out_dir, self.tmp_dir, ignore=shutil.ignore_patterns(CHECKPOINT))
        # The rows and snapshots written after the checkpoint's step top (an extension's
        # checkpoint is a few steps before the end) are written again by the resumed run.
        del self.rows[int(st["history_rows"]):]
        for _, name in self.snapshots[int(st["snapshot_count"]):]:
            (self.tmp_dir / "snapshots" / name).unlink(missing_ok=True)
        del self.snapshots[int(st["snapshot_count"]):]

    def resume_marks(self) -> dict:
        """What a checkpoint taken now adds to the solver's state: how many history rows and
        snapshots the record holds at this step top (checked, and trimmed to, on resume)."""
        return {"history_rows": len(self.rows), "snapshot_count": len(self.snapshots)}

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
        summary = {"format": RECORD_FORMAT, "method": self.method, "case": self.case_name,
                   "case_hash": self.case_hash,
                   "status": status, "message": message, "t_reached": float(t_reached),
                   "steps": int(steps), "wall_s": float(self.previous_wall_s + wall_s),
                   "code_version": code_version(), "versions": library_versions(), "units": RECORD_UNITS,
                   "snapshot_times": [t for t, _ in self.snapshots]}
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


def replace_directory(directory: Path, out_dir: Path):
    """Rename `directory` to `out_dir`, over the record there (if any). That record is renamed
    to this process's "previous" temporary first and removed only once the new one has its
    name; a process killed between the two renames leaves it there, and the next run into
    `out_dir` puts it back (`recover_temporaries`)."""
    old = None
    if out_dir.exists():
        old = temporary_name(out_dir, "previous")
        os.replace(out_dir, old)
    try:
        os.replace(directory, out_dir)
    except BaseException:
        if old is not None:
            os.replace(old, out_dir)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _check_resume_marks(out_dir, st, rows, snapshots):
    """A checkpoint's history_rows and snapshot_count against what the record holds: a record
    that lost history rows or snapshots cannot be resumed without a gap."""
    where = Path(out_dir)
    for key in ("history_rows", "snapshot_count"):
        if key not in st or st[key].shape != () or st[key].dtype.kind not in "iu" or int(st[key]) < 0:
            raise RecordError(f"{where / CHECKPOINT}: damaged or foreign checkpoint (no count {key!r}; written by "
                              "an older version?); run the case again")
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


def recover_temporaries(out_dir: Path) -> str:
    """Before a run into `out_dir` (under its lock): the temporaries of runs into it whose
    process is gone. A "previous" record (renamed aside the moment before the new one took its
    name) is put back when nothing has the name; every other temporary of exactly our pattern
    is removed. Returns a sentence of what was put back, or ""."""
    said = ""
    for path, kind, pid in _temporaries(out_dir):
        if pid == os.getpid() or _process_alive(pid):
            continue
        if kind == "previous" and not out_dir.exists():
            os.replace(path, out_dir)
            said = f"put back the record at {out_dir}, left aside by run {pid} that ended before it published its own"
        else:
            shutil.rmtree(path, ignore_errors=True)
    return said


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
    bounds by a compiled kernel). Float arrays must be finite."""
    kinds: str
    shape: tuple = ()
    low: int | None = None
    high: int | None = None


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


def read_history(run_dir, summary: dict | None = None):
    """history.csv as a pandas DataFrame (all columns float).

    With `summary` (the record's own), the history is validated as the comparisons need it,
    and any violation is a RecordError naming the record and the row: it ends with a whole
    line, has rows, every column `required_columns` names, finite values (NaN only where
    UNDEFINED_ALLOWED says), strictly increasing times, and reaches the summary's t_reached."""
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

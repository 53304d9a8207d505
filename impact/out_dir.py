"""What a run's `--out` may name, and the files a run keeps beside it (design §3, §10): the
temporaries `.DIR.jetbench-KIND-PID`, the writer's lock, the check of what is there before
anything is touched, and the rename that publishes a record over the one it replaces.
Nothing but names of exactly these forms, of a process that is gone, is ever removed."""
from __future__ import annotations

import json
import os
import re
import shutil
import time
from pathlib import Path

from .contract import RECORD_FORMAT, RecordError
from .reading import read_summary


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


class RecordLocked(RecordError):
    """Another live process is writing the record."""


class RecordExists(RecordError):
    """--out holds a record, and the run was asked neither to replace it nor to continue it."""


def describe_record(summary: dict) -> str:
    """'a complete sph record of case paper at t = 0.3 us', for messages."""
    return (f"a {summary.get('status')} {summary.get('method')} record of case {summary.get('case')!r} "
            f"at t = {float(summary.get('t_reached', 0.0)):g} us")


# What a record holds (design §3): a run's files, and the study's note of the run that made it.
RECORD_FILES = ("summary.json", "history.csv", "checkpoint.npz", "study_run.json", "log.txt")


def foreign_entries(record: Path) -> list[str]:
    """The entries of a record directory that no run or study of this program writes there
    (RECORD_FILES, and snapshots/ of VTU files and their snapshots.pvd): what replacing the
    record would delete."""
    out = []
    for entry in sorted(record.iterdir()):
        if entry.name == "snapshots" and entry.is_dir() and not entry.is_symlink():
            out += [f"snapshots/{p.name}" for p in sorted(entry.iterdir())
                    if p.is_symlink() or not p.is_file() or not (p.suffix == ".vtu" or p.name == "snapshots.pvd")]
        elif entry.name not in RECORD_FILES or entry.is_symlink() or not entry.is_file():
            out.append(entry.name)
    return out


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
        foreign = foreign_entries(out_dir)
        if foreign:
            shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
            raise RecordError(f"--out {out_dir} is a run record that also holds files this program did not write "
                              f"({shown}); nothing was written or removed; allowed: a record holding only its own "
                              f"files ({', '.join(RECORD_FILES)}, snapshots/*.vtu and snapshots.pvd): move the "
                              "others out first")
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
            fd = _open_lock_file(self.path)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _lock_holder(fd)
                os.close(fd)
                raise RecordLocked(f"{out_dir} is being written by another run ({holder}); wait for it to end "
                                   "or choose another --out") from None
            if os.pread(fd, 1, 0) and _lock_holder(fd, default=None) is None:
                os.close(fd)     # a file of that name that no run of this program wrote: leave it
                raise RecordError(f"{self.path} exists and is not a lock this program wrote; nothing was written; "
                                  "allowed: no file there, or a lock left by a run of this program (move the "
                                  "file away)")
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


def _open_lock_file(path: Path) -> int:
    """The lock file's descriptor, never through a link: O_NOFOLLOW refuses a symbolic link (whose
    target would be overwritten), and a file with another hard link is refused too."""
    import errno
    import stat

    allowed = "allowed: no file there, or a lock left by a run of this program"
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise RecordError(f"{path} is a symbolic link (to {os.readlink(path)}); nothing was written; "
                              f"{allowed}") from None
        raise
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
        os.close(fd)
        raise RecordError(f"{path} is not a plain file of its own (a hard link or a special file); nothing was "
                          f"written; {allowed}")
    return fd


def _lock_holder(fd, default="holder unknown"):
    """'pid N on host H since T' from a lock file's text, or `default` when it names nobody."""
    try:
        text = os.pread(fd, 4096, 0).decode()
        holder = json.loads(text)
        return f"pid {holder['pid']} on host {holder['host']} since {holder['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return default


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

"""Nothing lost (README "Run records", "When a run goes wrong"): `--out` replaces only a
record this program wrote, the record there survives every way a new run can end, damaged
checkpoints and histories are errors (exit 2) that leave the record as it was, a run whose
time step collapses ends "failed", and environment failures are one line with exit 2.

Where the point is about processes (SIGKILL, two writers), real processes are used.
"""
from __future__ import annotations

import errno
import filecmp
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from impact.reading import read_checkpoint, read_summary

from .conftest import PAPER, ROOT, signal_at_step

# Whole runs, clusters or a browser: `make test`, not `make test-fast`.
pytestmark = pytest.mark.integration


def _sph(*args):
    """`python -m sph` in this process: (exit code, stderr lines)."""
    from sph.__main__ import main

    return main(["run", str(PAPER), "--quiet", *map(str, args)])


def _tree(path: Path) -> dict:
    """Every file under `path` with its bytes: what "left as it was" compares."""
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _dead_pid() -> int:
    """The pid of a process that has ended (for temporaries a killed run leaves)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _interrupted_record(out: Path, monkeypatch, t_end="1", step=20):
    """An SPH record interrupted at `step` (a SIGINT served at that step top), resumable."""

    signal_at_step(monkeypatch, step, signal.SIGINT)
    assert _sph("--out", out, "--t-end", t_end) == 130
    monkeypatch.undo()
    assert read_summary(out)["status"] == "interrupted"


# --- what --out may name ---------------------------------------------------------------------

def test_out_naming_a_users_directory_or_file_is_refused_and_left_as_it_was(tmp_path, capsys):
    """The first data-loss command: `--out x/d` where d holds a user's file. Exit
    2 with one line naming what is there; the directory, the file, and a file given as --out,
    are untouched, and no hidden copy of anything is made."""
    d = tmp_path / "x" / "d"
    d.mkdir(parents=True)
    (d / "important.txt").write_text("precious\n")
    afile = tmp_path / "x" / "afile"
    afile.write_text("mine\n")
    before = _tree(tmp_path)
    for out, words in ((d, "is a directory that is not a run record (it holds important.txt)"),
                       (afile, "is a file, not a run record")):
        assert _sph("--out", out, "--t-end", "0.05") == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err
    link = tmp_path / "x" / "link"
    link.symlink_to(d)
    assert _sph("--out", link, "--t-end", "0.05") == 2
    assert "is a symbolic link" in capsys.readouterr().err
    link.unlink()
    assert _tree(tmp_path) == before
    assert sorted(p.name for p in (tmp_path / "x").iterdir()) == ["afile", "d"]   # nothing hidden beside


def test_a_record_is_replaced_only_with_overwrite(tmp_path, capsys):
    """A second run into a complete record is exit 2 naming the record, which keeps its bytes;
    `--overwrite` replaces it; an empty directory takes a new record."""
    out = tmp_path / "run"
    out.mkdir()                                   # empty: a new record may go there
    assert _sph("--out", out, "--t-end", "0.05") == 0
    before = _tree(out)
    assert _sph("--out", out, "--t-end", "0.1") == 2
    err = capsys.readouterr().err
    assert "holds a complete sph record of case 'paper' at t = 0.05 us; nothing was changed; --overwrite" in err
    assert _tree(out) == before
    assert _sph("--out", out, "--t-end", "0.1", "--overwrite") == 0
    assert read_summary(out)["t_reached"] == pytest.approx(0.1)


def test_the_lock_never_writes_through_a_link_or_over_a_users_file(tmp_path, capsys):
    """Data loss 1 of issue 40: `ln -s thesis.txt .rec.jetbench-lock` made the run write its
    pid into thesis.txt. A symbolic link, a hard link or a user's file in the lock's place is
    exit 2 with one line naming it; the user's file keeps its bytes and no record is made."""
    thesis = tmp_path / "thesis.txt"
    thesis.write_text("data\n")
    lock = tmp_path / ".rec.jetbench-lock"
    for make, words in ((lambda: lock.symlink_to(thesis), "is a symbolic link"),
                        (lambda: os.link(thesis, lock), "is not a plain file of its own"),
                        (lambda: lock.write_text("my notes\n"), "is not a lock this program wrote")):
        make()
        assert _sph("--out", tmp_path / "rec", "--t-end", "0.05") == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err
        assert thesis.read_text() == "data\n" and not (tmp_path / "rec").exists()
        lock_text = lock.read_text() if not lock.is_symlink() else None
        assert lock_text in (None, "data\n", "my notes\n")        # left as the user made it
        lock.unlink()


def test_overwrite_and_resume_refuse_a_record_holding_a_users_file(tmp_path, capsys):
    """Data loss 5 of issue 40: `--overwrite` deleted NOTES.txt inside a record. A record that
    holds a file no run or study writes is exit 2 naming it, for --overwrite and --resume alike;
    the record and the file keep their bytes."""
    out = tmp_path / "D"
    assert _sph("--out", out, "--t-end", "0.05") == 0
    (out / "NOTES.txt").write_text("n\n")
    (out / "snapshots" / "my_plot.png").write_bytes(b"png")
    before = _tree(out)
    for flag in ("--overwrite", "--resume"):
        assert _sph("--out", out, "--t-end", "0.1", flag) == 2
        err = capsys.readouterr().err
        assert "NOTES.txt, snapshots/my_plot.png" in err and err.count("\n") == 1, err
        assert _tree(out) == before


def test_the_cleanup_removes_only_this_programs_temporaries_of_dead_runs(tmp_path):
    """The third data-loss command: a user's `.mydata.backup-20190101` (and a name in an older
    pattern) beside the record survive a run; a temporary of exactly this program's pattern
    left by a dead run is removed; one of a live process (this one's parent) is left alone."""
    w = tmp_path / "w"
    w.mkdir()
    users = [w / ".mydata.backup-20190101", w / ".mydata.partial-12345", w / ".mydata.old-1-swap"]
    for p in users:
        p.mkdir()
        (p / "keep.txt").write_text("mine")
    dead = w / f".mydata.jetbench-partial-{_dead_pid()}"
    dead.mkdir()
    live = w / f".mydata.jetbench-partial-{os.getppid()}"
    live.mkdir()
    assert _sph("--out", w / "mydata", "--t-end", "0.05") == 0
    assert all((p / "keep.txt").read_text() == "mine" for p in users)
    assert not dead.exists() and live.exists()
    assert sorted(p.name for p in w.iterdir()) == sorted([p.name for p in users] + [live.name, "mydata"])


def test_a_record_left_aside_by_a_run_killed_while_publishing_is_put_back(tmp_path, capsys):
    """A run killed between its two renames (the old record renamed aside, the new one not
    yet in its place) leaves `.NAME.jetbench-previous-PID`: the next run into NAME puts it
    back before anything else, and says so."""
    out = tmp_path / "run"
    assert _sph("--out", out, "--t-end", "0.05") == 0
    before = _tree(out)
    aside = tmp_path / f".run.jetbench-previous-{_dead_pid()}"
    os.replace(out, aside)
    assert _sph("--out", out, "--t-end", "0.05") == 2          # it is a record again: no --overwrite
    err = capsys.readouterr().err
    assert "note: put back the record at" in err and "holds a complete sph record" in err
    assert _tree(out) == before and not aside.exists()


def test_sigkill_during_a_resume_keeps_the_record_and_a_second_resume_completes(tmp_path, monkeypatch):
    """The second data-loss command: a record interrupted at step 20; `--resume` in a real
    process, SIGKILLed once it is running (its work directory exists); the record is byte for
    byte the interrupted one, and `--resume` again completes it, equal to one uninterrupted
    run (same machine and threads)."""
    out = tmp_path / "run"
    _interrupted_record(out, monkeypatch, t_end="3")
    before = _tree(out)
    cmd = [sys.executable, "-m", "sph", "run", str(PAPER), "--out", str(out), "--t-end", "3", "--quiet"]
    proc = subprocess.Popen(cmd + ["--resume"], cwd=ROOT, stderr=subprocess.PIPE)
    work = tmp_path / f".run.jetbench-partial-{proc.pid}"
    deadline = time.time() + 120
    while not (work / "history.csv").exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.time() < deadline
        time.sleep(0.01)
    proc.kill()
    proc.wait()
    assert _tree(out) == before                                # the record, as it was
    again = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert read_summary(out)["status"] == "complete"
    assert not work.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    straight = subprocess.run([sys.executable, "-m", "sph", "run", str(PAPER), "--out", str(tmp_path / "straight"),
                               "--t-end", "3", "--quiet"], cwd=ROOT, capture_output=True, text=True)
    assert straight.returncode == 0, straight.stderr
    assert filecmp.cmp(out / "history.csv", tmp_path / "straight" / "history.csv", shallow=False)


def test_a_full_disk_while_publishing_keeps_the_old_record(tmp_path, monkeypatch, capsys):
    """ENOSPC injected where the summary is flushed (the last write before the rename): exit
    2, one line naming the error, the old record byte for byte, no temporaries left."""
    from impact.records import RunRecordWriter

    out = tmp_path / "run"
    assert _sph("--out", out, "--t-end", "0.05") == 0
    before = _tree(out)

    def full(self, directory, *args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(directory / "summary.json"))

    monkeypatch.setattr(RunRecordWriter, "_write_summary", full)
    assert _sph("--out", out, "--t-end", "0.1", "--overwrite") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "as it was" in err, err
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_impossible_out_is_one_line_and_exit_2(tmp_path, capsys):
    """A --out whose parent is a file, and one under /proc (not writable even by root)."""
    (tmp_path / "plain").write_text("x")
    for out in (tmp_path / "plain" / "run", Path("/proc/jetbench-nowhere/run")):
        assert _sph("--out", out, "--t-end", "0.05") == 2
        err = capsys.readouterr().err
        assert err.startswith("error: cannot write the record at") and err.count("\n") == 1, err


# --- a resume continues exactly the run it interrupted (design §10) ---------------------------

def _same_outputs(a: Path, b: Path):
    """history.csv and every snapshot byte-equal, and the same snapshot times: "one run"."""
    assert filecmp.cmp(a / "history.csv", b / "history.csv", shallow=False)
    assert read_summary(a)["snapshot_times"] == read_summary(b)["snapshot_times"]
    names = sorted(p.name for p in (a / "snapshots").iterdir())
    assert names == sorted(p.name for p in (b / "snapshots").iterdir())
    for name in names:
        assert filecmp.cmp(a / "snapshots" / name, b / "snapshots" / name, shallow=False), name


def test_a_second_ctrl_c_is_the_same_request_and_never_raises():
    """Silent-wrong-answer 4, its cause: the handler raised KeyboardInterrupt on a second
    Ctrl-C, wherever Python happened to be (inside Numba's dispatch: a SystemError; during a
    resume: the whole checkpoint traded for none). Now no signal raises: two, three Ctrl-C
    and a SIGTERM all leave one request, the first one's."""
    from impact.interrupt import StopRequest

    with StopRequest() as stop:
        for signum in (signal.SIGINT, signal.SIGINT, signal.SIGINT, signal.SIGTERM):
            os.kill(os.getpid(), signum)      # served at the next bytecode, in this thread
        assert stop.requested and stop.signal_name == "SIGINT"


def test_a_double_ctrl_c_during_a_resume_keeps_a_resumable_record(tmp_path, monkeypatch, capfd):
    """Data loss 4: Ctrl-C, --resume, then Ctrl-C twice within one step. Before: the
    record became "aborted by a second Ctrl-C; no checkpoint" and the next --resume was exit 2.
    Now: exit 130 with a checkpoint at the step top after the signals, the hint quoting every
    option, and a last --resume that equals one uninterrupted run byte for byte."""
    import impact.driver as driver

    out = tmp_path / "run"
    _interrupted_record(out, monkeypatch, t_end="2", step=20)
    original = driver.advance

    def advance(bar, t, step, dt):
        if step == 60:
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        original(bar, t, step, dt)

    monkeypatch.setattr(driver, "advance", advance)
    capfd.readouterr()
    assert _sph("--out", out, "--t-end", "2", "--resume") == 130
    monkeypatch.undo()
    err = capfd.readouterr().err
    assert "note: stopping at the top of the step now running" in err
    assert f"--out {out} --t-end 2 --quiet --resume" in err             # every option of the command
    assert read_summary(out)["status"] == "interrupted"
    assert int(read_checkpoint(out)["step"]) == 60
    assert _sph("--out", out, "--t-end", "2", "--resume") == 0
    assert _sph("--out", tmp_path / "straight", "--t-end", "2") == 0
    _same_outputs(out, tmp_path / "straight")


def test_resume_alone_continues_to_the_records_own_end(tmp_path, monkeypatch):
    """Silent wrong answer 6, the hint: `run --t-end 1.5`, Ctrl-C, then the hint's
    `--resume`. Before: without --t-end it went on to the case's 90 µs. Now the record keeps
    its end and snapshot times (summary t_end, resolved_case) and --resume alone continues to
    them: the record equals one run to 1.5 µs."""
    out = tmp_path / "run"
    _interrupted_record(out, monkeypatch, t_end="1.5", step=20)
    assert _sph("--out", out, "--resume") == 0
    assert read_summary(out)["t_reached"] == 1.5
    assert _sph("--out", tmp_path / "straight", "--t-end", "1.5") == 0
    _same_outputs(out, tmp_path / "straight")


@pytest.mark.parametrize("first_end, new_end", [("8", "10"), ("8", "5")], ids=["later", "earlier"])
def test_resume_to_another_end_equals_one_run_to_it(tmp_path, monkeypatch, first_end, new_end):
    """Silent wrong answer 6: a run to 8 µs interrupted at step 100 (1.4 µs), resumed with
    --t-end 10 (the 9 µs snapshot and the 10 µs end, which a run to 8 never takes) or
    --t-end 5 (its own end snapshot). Before: the checkpoint's pending snapshot times, those
    of a run to 8 µs, were kept, so snapshots were missing or extra and the steps around them
    differed. Now they are rebuilt for the new end: the record equals one run to it."""
    out = tmp_path / "run"
    _interrupted_record(out, monkeypatch, t_end=first_end, step=100)
    assert _sph("--out", out, "--t-end", new_end, "--resume") == 0
    assert _sph("--out", tmp_path / "straight", "--t-end", new_end) == 0
    _same_outputs(out, tmp_path / "straight")
    assert read_summary(out)["snapshot_times"][-1] == float(new_end)


def test_resume_to_another_end_after_the_end_shaped_its_steps_is_refused(tmp_path, monkeypatch, capsys):
    """A checkpoint taken after the end time shortened a step continues only the run to that
    end: a run to a later end takes other steps from there, so no byte-equal record exists.
    Exit 2 saying how to go on, the record untouched; --resume alone still completes it."""
    out = tmp_path / "run"
    assert _sph("--out", tmp_path / "straight", "--t-end", "1") == 0
    last = read_summary(tmp_path / "straight")["steps"]
    # Served at the last step top, t = 1 µs itself: after the steps the end time shortened.
    _interrupted_record(out, monkeypatch, t_end="1", step=last)
    assert bool(read_checkpoint(out)["end_shaped"])
    before = _tree(out)
    capsys.readouterr()
    assert _sph("--out", out, "--t-end", "2", "--resume") == 2
    err = capsys.readouterr().err
    assert "shortened to land on its end time 1 us" in err and "--resume alone continues it to 1 us" in err
    assert _tree(out) == before
    assert _sph("--out", out, "--resume") == 0
    _same_outputs(out, tmp_path / "straight")


def test_resume_with_other_options_is_refused_naming_them(tmp_path, monkeypatch, capsys):
    """Other options than the end time are refused (exit 2), naming the differing keys with
    both values, the record untouched; so are other snapshot times before the checkpoint."""
    out = tmp_path / "run"
    _interrupted_record(out, monkeypatch, t_end="1", step=20)
    before = _tree(out)
    capsys.readouterr()
    assert _sph("--out", out, "--resume", "--set", "sph.courant=0.2") == 2
    assert "sph.courant: 0.3 there, 0.2 now" in capsys.readouterr().err
    assert _sph("--out", out, "--resume", "--set", "sph.snapshots=[0.0, 0.1]") == 2
    assert "its snapshot times up to 1 us were [0.0], and are [0.0, 0.1] now" in capsys.readouterr().err
    assert _tree(out) == before


# --- damaged checkpoints and histories, on resume ---------------------------------------------

def _damage_truncated(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _damage_bit_flip(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))


def _damage_shape(path):
    st = read_checkpoint(path.parent)
    st["x"] = st["x"][:-7]                        # 7 particles fewer: a kernel would read past it
    with open(path, "wb") as fh:
        np.savez(fh, **st)


def _damage_index(path):
    st = read_checkpoint(path.parent)
    st["index"][0] = 10 ** 9                      # a neighbour index beyond every array
    with open(path, "wb") as fh:
        np.savez(fh, **st)


def _damage_missing_key(path):
    st = read_checkpoint(path.parent)
    del st["rho"]
    with open(path, "wb") as fh:
        np.savez(fh, **st)


def _set_in_checkpoint(key, value, index=None):
    """A damage of issue 40, silent wrong answer 7: one checkpoint value set out of its range."""
    def damage(path):
        st = read_checkpoint(path.parent)
        if index is None:
            st[key] = np.asarray(value, dtype=st[key].dtype)
        else:
            st[key][index] = value
        with open(path, "wb") as fh:
            np.savez(fh, **st)
    return damage


def _history_edit(edit):
    """Issue 40, silent wrong answer 8: a resume kept a damaged history and published it complete."""
    def damage(path):
        history = path.parent / "history.csv"
        lines = history.read_text().splitlines(keepends=True)
        history.write_text("".join(edit(lines)))
    return damage


def _nan_in_row_3(lines):
    cells = lines[3].rstrip("\n").split(",")
    cells[lines[0].rstrip("\n").split(",").index("p8.ur")] = "nan"
    return lines[:3] + [",".join(cells) + "\n"] + lines[4:]


def _damage_lost_rows(path):
    history = path.parent / "history.csv"
    lines = history.read_text().splitlines(keepends=True)
    history.write_text("".join(lines[:5] + lines[9:]))      # four whole rows gone


@pytest.mark.parametrize("damage, words", [
    (_damage_truncated, r"checkpoint.npz: damaged or foreign checkpoint \(BadZipFile"),
    (_damage_bit_flip, r"checkpoint.npz: damaged or foreign checkpoint"),
    (_damage_shape, r"checkpoint.npz: damaged or foreign checkpoint: 'x' has shape \(1465, 3\), expected \(1472, 3\)"),
    (_damage_index, r"checkpoint.npz: damaged or foreign checkpoint: 'index' has values in \[.*1000000000\]"),
    (_damage_missing_key, r"checkpoint.npz: damaged or foreign checkpoint: no 'rho'"),
    (_damage_lost_rows, r"history.csv: 16 rows, but the checkpoint at step 20 was taken after 20"),
    (_set_in_checkpoint("t", 1e9), r"its time t = 1000000000.0 us is outside the record's span \[0, "),
    (_set_in_checkpoint("t", -5.0), r"its time t = -5.0 us is outside the record's span"),
    (_set_in_checkpoint("dt_prev", -1.0), r"'dt_prev' has a value -1.0, expected > 0"),
    (_set_in_checkpoint("rho", 0.0, 7), r"'rho' has a value 0.0, expected > 0"),
    (_set_in_checkpoint("m", -1.0, 7), r"'m' has a value -1.0, expected > 0"),
    (_set_in_checkpoint("h", 0.0, slice(None)), r"'h' has a value 0.0, expected > 0"),
    (_history_edit(_nan_in_row_3), r"history.csv: damaged history: p8.ur is nan at data row 3"),
    (_history_edit(lambda ls: ls[:3] + [ls[4], ls[3]] + ls[5:]), r"time does not increase at data row 4"),
    (_history_edit(lambda ls: ls[:4] + [ls[3]] + ls[5:]), r"time does not increase at data row 4"),
], ids=["truncated", "bit-flip", "shape", "index", "missing-key", "lost-rows", "t-late", "t-negative", "dt",
        "rho", "m", "h", "nan-row", "swapped-rows", "duplicated-row"])
def test_a_damaged_record_is_refused_on_resume_and_left_as_it_was(tmp_path, monkeypatch, capsys, damage, words):
    """Each damage a record can suffer (cut, non-finite, empty, out of order…): exit 2 naming the file and what is wrong (no traceback, no
    segfault), and the record, damaged as it is, still there for the user to look at."""
    import re

    out = tmp_path / "run"
    _interrupted_record(out, monkeypatch)
    damage(out / "checkpoint.npz")
    before = _tree(out)
    capsys.readouterr()
    assert _sph("--out", out, "--t-end", "1", "--resume") == 2
    err = capsys.readouterr().err
    assert re.search(words, err) and err.count("\n") == 1, err
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_damaged_fem_checkpoint_is_refused(tmp_path, monkeypatch, capsys):
    """The FEM's checkpoint is checked against its own grid: a probe element outside it."""
    import reference_fem.run as module
    from impact.case import load_case
    from reference_fem.__main__ import main

    signal_at_step(monkeypatch, 20, signal.SIGTERM)
    out = tmp_path / "run"
    module.run(load_case(PAPER, {"fem.t_end": 1.0}), out, quiet=True)
    monkeypatch.undo()
    st = read_checkpoint(out)
    st["probe_elements"][0] = 1800                # the paper mesh has elements 0..1799
    with open(out / "checkpoint.npz", "wb") as fh:
        np.savez(fh, **st)
    assert main(["run", str(PAPER), "--out", str(out), "--t-end", "1", "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "'probe_elements' has values in [" in err and "1800], expected [0, 1800)" in err, err
    # Issue 40, 7: a nodal mass of 0 gave a ZeroDivisionError; it is outside the state's invariants.
    st["probe_elements"][0] = 0
    st["M"][5] = 0.0
    with open(out / "checkpoint.npz", "wb") as fh:
        np.savez(fh, **st)
    assert main(["run", str(PAPER), "--out", str(out), "--t-end", "1", "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "'M' has a value 0.0, expected > 0" in err and err.count("\n") == 1, err


# --- a run that would never end -----------------------------------------------------------------

@pytest.mark.parametrize("solver, sets, words", [
    ("sph", ["sph.max_steps=10"], r"more than sph\.max_steps = 10 steps to reach t_end = 1 us.* set by particle \d+"),
    ("fem", ["fem.min_dt_ratio=0.9"], r"below fem\.min_dt_ratio = 0\.9 of the first step's .* set by element \d+"),
], ids=["sph-steps", "fem-ratio"])
def test_a_collapsing_time_step_ends_the_run_failed_naming_who_sets_it(tmp_path, capsys, solver, sets, words):
    """The collapse rule, tripped by tightening its declared limits: the SPH's first step is
    about 0.014 us, so 1 us takes about 70 steps, more than 10; the FEM's stable step falls
    by more than 10 % within 0.2 us as the impact compresses the bottom corner. Exit 1, a
    "failed" record that keeps its history, and a message naming the particle or element."""
    import re

    from reference_fem.__main__ import main as fem_main
    from sph.__main__ import main as sph_main

    main = sph_main if solver == "sph" else fem_main
    out = tmp_path / "run"
    args = ["run", str(PAPER), "--out", str(out), "--t-end", "1", "--quiet"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 1
    s = read_summary(out)
    assert s["status"] == "failed" and re.search(words, s["message"]), s["message"]
    assert "time step collapsed" in s["message"]


# --- comparisons read only whole, sound histories ---------------------------------------------

def _rows(path):
    return path.read_text().splitlines(keepends=True)


def _cut_mid_line(h):
    text = h.read_text()
    h.write_text(text[: len(text) - 25])


def _set_cell(h, row, column, text):
    """Data row `row` (1-based), the cell of `column`, replaced by `text`."""
    lines = _rows(h)
    header = lines[0].rstrip("\r\n").split(",")
    cells = lines[row].rstrip("\r\n").split(",")
    cells[header.index(column)] = text
    lines[row] = ",".join(cells) + "\r\n"
    h.write_text("".join(lines))


def _nan_cell(h):
    _set_cell(h, 3, "p8.ur", "nan")


def _inf_cell(h):
    _set_cell(h, 3, "shape.detached_mass", "inf")


def _empty_cell(h):
    _set_cell(h, 4, "energy.total", "")


def _out_of_order(h):
    lines = _rows(h)
    lines[3], lines[4] = lines[4], lines[3]
    h.write_text("".join(lines))


def _ends_early(h):
    lines = _rows(h)
    h.write_text("".join(lines[: len(lines) // 2]))


def _no_probe_column(h):
    import pandas as pd

    frame = pd.read_csv(h, dtype=float).drop(columns=["p8.vr"])
    frame.to_csv(h, index=False)


def _header_only(h):
    h.write_text(_rows(h)[0])


def _no_snapshots(h):
    shutil.rmtree(h.parent / "snapshots")


def _rows_deleted(h):
    """Issue 40, silent wrong answer 9: `sed -i 3,5d history.csv` (rows inside, the end kept)."""
    lines = _rows(h)
    h.write_text("".join(lines[:2] + lines[5:]))


def _another_format(h):
    """Issue 40, 9: a summary of another record format, which only record_check refused."""
    import json

    s = json.loads((h.parent / "summary.json").read_text())
    s["format"] = "jetbench-run-record/2"
    (h.parent / "summary.json").write_text(json.dumps(s))


@pytest.mark.parametrize("damage, words", [
    (_cut_mid_line, "its last line is cut off"),
    (_nan_cell, r"p8.ur is nan \(empty, cut or not finite\) at data row 3"),
    (_inf_cell, r"shape.detached_mass is inf .* at data row 3"),
    (_empty_cell, r"energy.total is nan \(empty, cut or not finite\) at data row 4"),
    (_out_of_order, r"time does not increase at data row 4"),
    (_ends_early, r"it ends at t = .* before the t_reached = 0.3 us of its summary"),
    (_no_probe_column, r"history lacks the column\(s\) p8.vr"),
    (_header_only, r"a header and no rows"),
    (_no_snapshots, r"no snapshots/snapshots.pvd"),
    (_rows_deleted, r"damaged history: \d+ rows where its cadence asks \d+ .*rows are missing or added"),
    (_another_format, r"record format 'jetbench-run-record/2'; this program reads 'jetbench-run-record/1'"),
], ids=["cut", "nan", "inf", "empty", "order", "early", "column", "header", "snapshots", "rows", "format"])
def test_comparisons_refuse_a_corrupt_history_naming_record_and_row(tmp_path, capsys, short_record, damage, words):
    """`comparisons check` on a record whose history was damaged each way listed here:
    exit 2 with the record's path and the row, never a gate computed on part of a run."""
    import re

    from comparisons.__main__ import main as compare

    rec = tmp_path / "sph"
    shutil.copytree(short_record, rec)
    damage(rec / "history.csv")
    assert compare(["check", "--case", str(PAPER), "--sph", str(rec)]) == 2
    err = capsys.readouterr().err
    assert str(rec) in err and re.search(words, err), err


@pytest.fixture(scope="module")
def short_record(tmp_path_factory) -> Path:
    """One SPH record to 0.3 us, made once for the corrupt-history cases."""
    where = tmp_path_factory.mktemp("short") / "run"
    assert _sph("--out", where, "--t-end", "0.3") == 0
    return where


def test_a_sound_short_record_passes_the_validation(short_record):
    """The control of the cases above: the same record undamaged loads (so each refusal is
    the damage's, not the validation's)."""
    from comparisons.vv.runs import load_run

    run = load_run(short_record, "sph")
    assert run.history["t"].iloc[-1] == pytest.approx(0.3) and len(run.snapshots) >= 1

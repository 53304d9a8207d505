"""One writer per record, and a finished run extended to a later end time (design §3, §10)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from impact.case import load_case
from impact.reading import read_summary

from .conftest import PAPER, ROOT

# Whole runs, clusters or a browser: `make test`, not `make test-fast`.
pytestmark = pytest.mark.integration

MODULES = {"sph": "sph", "fem": "reference_fem"}


def _command(solver, out, *extra, case=PAPER):
    return [sys.executable, "-m", MODULES[solver], "run", str(case), "--out", str(out), "--quiet", *extra]


def _wait_for_lock(lock, pid, proc, timeout=120):
    """Until the lock file beside the record names `pid` (the run has started writing)."""
    deadline = time.time() + timeout
    while True:
        assert proc.poll() is None, proc.stderr.read()
        try:
            if json.loads(lock.read_text())["pid"] == pid:
                return
        except (OSError, ValueError, KeyError):
            pass
        assert time.time() < deadline, "the run took no lock"
        time.sleep(0.05)


def test_a_second_run_into_a_record_being_written_is_refused_and_a_dead_runs_lock_is_taken_over(tmp_path):
    """Two real processes: while the first writes D, a second `run --out D` and a `--resume`
    of D exit 2 naming the first's pid and host, and leave D to it; after the first is killed
    outright (SIGKILL: no chance to clean up), a new run takes the lock over, says whose it
    was, and completes."""
    out = tmp_path / "D"
    lock = tmp_path / ".D.jetbench-lock"
    first = subprocess.Popen(_command("sph", out, "--resolution", "2", "--t-end", "60"), cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_lock(lock, first.pid, first)
        for extra in ((), ("--resume",)):
            second = subprocess.run(_command("sph", out, "--t-end", "0.05", *extra), cwd=ROOT, capture_output=True,
                                    text=True, timeout=120)
            print(second.stderr.strip())
            assert second.returncode == 2, second.stderr
            assert f"is being written by another run (pid {first.pid} on host " in second.stderr
            assert "Traceback" not in second.stderr
        assert first.poll() is None                         # the first run goes on
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    assert lock.exists()                                     # left behind by the killed run
    third = subprocess.run(_command("sph", out, "--t-end", "0.05"), cwd=ROOT, capture_output=True, text=True,
                           timeout=120)
    print(third.stderr.strip())
    assert third.returncode == 0, third.stderr
    assert f"took over the lock of {out} left by a run that is gone (pid {first.pid} on host" in third.stderr
    assert read_summary(out)["status"] == "complete"
    assert not lock.exists()                                 # a run that ends removes its lock


@pytest.mark.parametrize("solver, first_end, later_end, snapshots", [
    ("sph", 0.4, 1.0, [0.0, 0.3, 0.7, 1.0]),
    ("fem", 2.0, 5.0, [0.0, 1.0, 3.5, 5.0])])
def test_a_complete_run_extended_to_a_later_end_equals_one_run_to_it(tmp_path, solver, first_end, later_end,
                                                                    snapshots):
    """`run --out D --t-end T1`, then `run --out D --resume --t-end T2`: the history and the
    snapshots equal those of one run to T2, byte for byte (same machine and threads). The
    case hash leaves out the end time, and the record keeps it as its own field."""
    # The case's own snapshot list: the first run keeps those up to T1, the later ones are
    # the extension's, as with the paper case's Fig. 6 frames.
    text = PAPER.read_text()
    frames = '["0 us", "9 us", "30 us", "50 us", "85 us"]'
    assert text.count(frames) == 2
    case = tmp_path / "paper.toml"
    case.write_text(text.replace(frames, "[" + ", ".join(f'"{t} us"' for t in snapshots) + "]"))
    extended, single = tmp_path / "extended", tmp_path / "single"
    for cmd in (_command(solver, extended, "--t-end", str(first_end), case=case),
                _command(solver, extended, "--t-end", str(later_end), "--resume", case=case),
                _command(solver, single, "--t-end", str(later_end), case=case)):
        res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    a, b = read_summary(extended), read_summary(single)
    assert a["status"] == b["status"] == "complete" and a["t_end"] == b["t_end"] == later_end
    assert a["resumed_from_step"] > 0 and a["steps"] == b["steps"]
    assert a["case_hash"] == b["case_hash"] == load_case(PAPER, {f"{solver}.t_end": first_end}).hash(solver)
    # The record holds the contract's files and nothing of the run's work (design §3): the
    # checkpoint an extension starts from, saved near the end, and no candidate beside it.
    for record in (extended, single):
        assert sorted(p.name for p in record.iterdir()) == ["checkpoint.npz", "history.csv", "log.txt", "snapshots",
                                                              "summary.json"]
    assert (extended / "history.csv").read_bytes() == (single / "history.csv").read_bytes()
    names = sorted(p.name for p in (single / "snapshots").iterdir())
    assert names == sorted(p.name for p in (extended / "snapshots").iterdir()) and len(names) == 5
    for name in names:
        assert (extended / "snapshots" / name).read_bytes() == (single / "snapshots" / name).read_bytes(), name


def test_extending_needs_a_later_end(tmp_path):
    """--resume of a complete record without a later --t-end is refused, naming its end."""
    out = tmp_path / "D"
    assert subprocess.run(_command("sph", out, "--t-end", "0.05"), cwd=ROOT, capture_output=True).returncode == 0
    res = subprocess.run(_command("sph", out, "--t-end", "0.05", "--resume"), cwd=ROOT, capture_output=True,
                         text=True)
    assert res.returncode == 2 and "status 'complete' at t = 0.05 us; nothing is left to run" in res.stderr
    assert read_summary(out)["status"] == "complete"

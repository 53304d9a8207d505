"""design §10: bad input, numerical blow-up, interruption and resume, killed runs.

Bad input goes through the real command line (`python -m sph run`, in-process): each class
must exit with status 2, name the key, the value and what is allowed, and leave no record.
"""
import filecmp
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from impact.case import load_case
from impact.contract import RecordError
from impact.reading import read_checkpoint, read_history, read_summary

from .conftest import PAPER, ROOT, scale_time_step, signal_at_step

PAPER_TEXT = PAPER.read_text()


def _mutated(old, new):
    assert old in PAPER_TEXT, old
    return PAPER_TEXT.replace(old, new, 1)


# (label, case text or None for the paper case, extra CLI arguments, what the message must hold:
#  the key, the value and the allowed range, in that order).
BAD_INPUTS = [
    ("zero size", _mutated('radius = "0.24 cm"', 'radius = "0 cm"'), [],
     r"'geometry.radius' has value '0 cm'.*allowed: a length > 0"),
    ("negative size", _mutated('height = "0.75 cm"', 'height = "-0.75 cm"'), [],
     r"'geometry.height' has value '-0.75 cm'.*allowed: a length > 0"),
    ("negative speed", _mutated('velocity = "100 m/s"', 'velocity = "-100 m/s"'), [],
     r"'impact.velocity' has value '-100 m/s'.*allowed: a speed > 0"),
    ("unknown key", _mutated('radius = "0.24 cm"', 'raduis = "0.24 cm"'), [],
     r"unknown key 'geometry.raduis' \(value '0.24 cm'\); did you mean 'geometry.radius'"),
    ("wrong type", None, ["--set", "sph.resolution=two"],
     r"'sph.resolution' has value 'two'; allowed: an integer >= 1"),
    ("wrong unit", _mutated('velocity = "100 m/s"', 'velocity = "100 kg"'), [],
     r"'impact.velocity' has value '100 kg'.*not a velocity.*allowed: a speed > 0"),
    ("unparseable unit", _mutated('radius = "0.24 cm"', 'radius = "0.24 blorps"'), [],
     r"'geometry.radius' has value '0.24 blorps'.*allowed: a length > 0"),
    ("missing EOS parameter", _mutated('gamma0 = 1.97\n', ''), [],
     r"missing key 'material.eos.gamma0' \(Grüneisen gamma γ0\); allowed: a number >= 0"),
    ("Courant number 0", None, ["--set", "sph.courant=0"],
     r"'sph.courant' has value 0; allowed: a number in \[0.001, 1\]"),
    ("Courant number above 1", None, ["--set", "sph.courant=1.5"],
     r"'sph.courant' has value 1.5; allowed: a number in \[0.001, 1\]"),
    ("end time not positive", None, ["--t-end", "0"],
     r"'sph.t_end' has value 0; allowed: a time > 0"),
    ("snapshot outside the run", None, ["--set", 'sph.snapshots=["0 us", "120 us"]'],
     r"'sph.snapshots' has value 120.0 us; allowed: times in \[0, sph.t_end = 90.0\] us"),
    ("probe outside the body", _mutated('[[probes]]', '[[probes]]\nname = "far"\nr = "0.5 cm"\nz = "0.1 cm"\n\n[[probes]]'), [],
     r"probes\[0\] \(far\): point \(r=0.5, z=0.1\) cm is outside the body; allowed: 0 <= r <= 0.24"),
    ("paper layout, other geometry", _mutated('radius = "0.24 cm"', 'radius = "0.3 cm"'), [],
     r"'sph.layout' has value 'paper', which needs geometry.radius = 0.24 cm.*allowed"),
    ("resolution beyond memory", None, ["--resolution", "1000"],
     r"'sph.resolution' has value 1000: about 1.47e\+12 particles.*GB available on this machine; allowed: sph.resolution <= \d+"),
    ("non-finite value", _mutated('height = "0.75 cm"', 'height = "inf cm"'), [],
     r"'geometry.height' has value 'inf cm'; allowed: a finite number"),
    ("malformed override", None, ["--set", "sph.courant"],
     r"--set 'sph.courant': expected KEY=VALUE"),
    ("negative checkpoint interval", None, ["--checkpoint-every", "-5"],
     r"--checkpoint-every has value -5; allowed: a number of steps >= 0"),
    # Bounded parsing: each of these hung the loader or ran a solver for ever before.
    ("Courant number below the floor", None, ["--set", "sph.courant=1e-4"],
     r"'sph.courant' has value 0.0001; allowed: a number in \[0.001, 1\]"),
    ("a power of a power", None, ["--set", 'geometry.radius="10**10**10 cm"'],
     r"'geometry.radius' has value '10\*\*10\*\*10 cm'.*a power of a power.*allowed: a length > 0"),
    ("an exponent beyond 100", None, ["--set", 'geometry.radius="10**1000 cm"'],
     r"'geometry.radius' has value '10\*\*1000 cm'.*exponent 1000 is beyond 100"),
    ("a 400-digit resolution", None, ["--resolution", "9" * 400],
     r"'sph.resolution' has value an integer of 400 digits; allowed: an integer >= 1, at most 1e\+09"),
    ("a 5000-digit integer", None, ["--set", "sph.history_every=" + "9" * 5000],
     r"'sph.history_every' has value '9{20}.*allowed: an integer >= 1"),
]


@pytest.mark.parametrize("text, args, message", [b[1:] for b in BAD_INPUTS], ids=[b[0] for b in BAD_INPUTS])
def test_bad_input_exits_2_with_key_value_allowed_and_no_record(tmp_path, capsys, text, args, message):
    from sph.__main__ import main

    case = PAPER if text is None else tmp_path / "case.toml"
    if text is not None:
        case.write_text(text)
    out = tmp_path / "run"
    assert main(["run", str(case), "--out", str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert err.count("\n") == 1                   # one message, one line
    assert not out.exists() and list(tmp_path.glob(".run*")) == []


def test_fem_memory_check_names_the_element_size(tmp_path, capsys):
    from reference_fem.__main__ import main

    out = tmp_path / "run"
    assert main(["run", str(PAPER), "--out", str(out), "--set", "fem.element_size=1e-5"]) == 2
    assert re.search(r"'fem.element_size' has value 1e-05: about 1.8e\+09 elements.*allowed: fem.element_size >= ",
                     capsys.readouterr().err)
    assert not out.exists()


# --- numerical blow-up -------------------------------------------------------------------

def test_sph_blow_up_from_an_absurd_time_step_is_diagnosed(tmp_path, monkeypatch):
    """Thirty times the CFL step must end "failed", naming the first bad particle and the
    time, with the records up to then readable; never "complete"."""
    from sph.run import run

    case = load_case(PAPER, {"sph.t_end": 5.0})
    scale_time_step(monkeypatch, "sph", 30.0)
    s = run(case, tmp_path / "run", quiet=True)
    assert s["status"] == "failed"
    assert re.search(r"at t = [\d.e+-]+ us.*particle \d+", s["message"]), s["message"]
    summary, history = read_summary(tmp_path / "run"), read_history(tmp_path / "run")
    assert summary["status"] == "failed" and summary["message"] == s["message"]
    assert len(history) == s["steps"] + 1 and history["t"].iloc[-1] == pytest.approx(s["t_reached"])


@pytest.mark.parametrize("solver", ["sph", "fem"])
def test_energy_error_above_the_setting_fails_with_a_diagnosis(tmp_path, solver):
    """The energy balance holds to ~0.1 % here (test_sph, test_fem); a limit of 1e-9 must trip
    within the first microsecond and name a particle or an element."""
    if solver == "sph":
        from sph.run import run
    else:
        from reference_fem.run import run
    case = load_case(PAPER, {f"{solver}.t_end": 1.0, f"{solver}.max_energy_error": 1e-9})
    s = run(case, tmp_path / "run", quiet=True)
    assert s["status"] == "failed"
    assert re.search(rf"total energy changed by .*\(limit {solver}.max_energy_error = .* (particle|element) \d+",
                     s["message"]), s["message"]
    assert read_summary(tmp_path / "run")["status"] == "failed"


def test_fem_diagnosis_names_the_first_bad_node_and_element():
    from reference_fem.output import diagnose as _diagnose

    x = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]])
    v = np.zeros((4, 2))
    conn = np.array([[0, 1, 2, 3]])
    E, rho, p = np.zeros(1), np.full(1, 2.5), np.zeros(1)
    assert _diagnose(1.0, x, v, E, rho, p, conn) is None
    x2 = x.copy()
    x2[2, 1] = -0.01
    assert _diagnose(1.0, x2, v, E, rho, p, conn).startswith("node below the wall z = 0 at t = 1 us: node 2")
    v2 = v.copy()
    v2[3, 0] = np.inf
    assert _diagnose(1.0, x, v2, E, rho, p, conn).startswith("non-finite state at t = 1 us: node 3")
    assert _diagnose(1.0, x, v, np.array([np.nan]), rho, p, conn).startswith("non-finite state at t = 1 us: element 0")


# --- interruption and resume ---------------------------------------------------------------

def _same_records(a: Path, b: Path):
    assert filecmp.cmp(a / "history.csv", b / "history.csv", shallow=False)
    names = sorted(p.name for p in (a / "snapshots").iterdir())
    assert names == sorted(p.name for p in (b / "snapshots").iterdir()) and len(names) >= 3
    for name in names:
        assert filecmp.cmp(a / "snapshots" / name, b / "snapshots" / name, shallow=False), name


# The ALE case erodes from step 449 (a transit-time ratio of 0.3 on the 0.04 cm mesh), so the
# resumed run carries eroded elements, their fixed nodes and E_before across the checkpoint.
ALE_ERODING = {"fem.mode": "ale", "fem.element_size": 0.04, "fem.ale_erosion_dt_ratio": 0.3, "fem.t_end": 40.0,
               "fem.snapshots": [0.0, 15.0, 30.0]}


@pytest.mark.parametrize("solver, signum, overrides, step_cut", [
    ("sph", signal.SIGINT, {"sph.t_end": 2.0, "sph.snapshots": [0.0, 0.7, 1.5]}, 57),
    ("fem", signal.SIGTERM, {"fem.t_end": 2.0, "fem.snapshots": [0.0, 0.7, 1.5]}, 57),
    ("fem", signal.SIGTERM, ALE_ERODING, 600),
    # r–z: the areas, the image kinds and the axis images' count cross the checkpoint too.
    ("sph", signal.SIGTERM, {"sph.geometry": "axisymmetric", "sph.layout": "paper", "sph.resolution": 2,
                             "sph.t_end": 2.0, "sph.snapshots": [0.0, 0.7, 1.5]}, 57)],
    ids=["sph", "fem", "fem-ale-eroding", "sph-rz"])
def test_interrupt_then_resume_equals_the_uninterrupted_run(tmp_path, monkeypatch, solver, signum, overrides,
                                                            step_cut):
    """design §10: a signal ends the run "interrupted" with a checkpoint; `--resume` continues
    it, and history.csv and every snapshot equal those of a run never interrupted, byte for
    byte (same machine and threads: the state, the neighbour list and the order of every
    sum are restored, so nothing but the same arithmetic happens)."""
    if solver == "sph":
        import sph.run as module
    else:
        import reference_fem.run as module
    case = load_case(PAPER, overrides)
    straight = module.run(case, tmp_path / "straight", quiet=True)
    if overrides is ALE_ERODING:
        assert straight["eroded_elements"] > 0

    signal_at_step(monkeypatch, step_cut, signum)
    s = module.run(case, tmp_path / "cut", quiet=True, checkpoint_every=20)
    assert s["status"] == "interrupted" and s["signal"] == signal.Signals(signum).name
    assert read_summary(tmp_path / "cut")["checkpoint"] == "checkpoint.npz"
    # `advance` reports the step just begun; the request is served at its top.
    assert int(read_checkpoint(tmp_path / "cut")["step"]) == step_cut
    if overrides is ALE_ERODING:
        assert not read_checkpoint(tmp_path / "cut")["alive"].all()    # erosion is part of the state
    monkeypatch.undo()

    resumed = module.run(case, tmp_path / "cut", quiet=True, resume=True)
    assert resumed["status"] == "complete" and resumed["resumed_from_step"] == step_cut
    _same_records(tmp_path / "straight", tmp_path / "cut")


def test_resume_refuses_a_complete_record_and_another_case(tmp_path, capsys):
    from sph.__main__ import main

    out = tmp_path / "run"
    assert main(["run", str(PAPER), "--out", str(out), "--quiet", "--t-end", "0.3"]) == 0
    assert main(["run", str(PAPER), "--out", str(out), "--quiet", "--t-end", "0.3", "--resume"]) == 2
    assert "status 'complete' at t = 0.3 us; nothing is left to run" in capsys.readouterr().err
    assert read_summary(out)["status"] == "complete"            # left as it was
    assert main(["run", str(PAPER), "--out", str(tmp_path / "none"), "--resume", "--t-end", "0.3"]) == 2
    assert "not a run record" in capsys.readouterr().err


def test_resume_refuses_another_case(tmp_path, monkeypatch, capsys):
    from sph.__main__ import main

    signal_at_step(monkeypatch, 5, signal.SIGINT)
    out = tmp_path / "run"
    assert main(["run", str(PAPER), "--out", str(out), "--quiet", "--t-end", "1"]) == 130
    monkeypatch.undo()
    capsys.readouterr()
    assert main(["run", str(PAPER), "--out", str(out), "--quiet", "--t-end", "1", "--set", "sph.courant=0.2",
                 "--resume"]) == 2
    assert "made from another case or other settings" in capsys.readouterr().err
    assert read_summary(out)["status"] == "interrupted"          # still resumable


def test_comparisons_refuse_an_interrupted_record(tmp_path, monkeypatch, capsys):
    """A half-run is never compared as if it were done: `comparisons check` exits 2 naming
    the record's status."""
    import sph.run as module
    from comparisons.__main__ import main as compare

    signal_at_step(monkeypatch, 5, signal.SIGINT)
    module.run(load_case(PAPER, {"sph.t_end": 1.0}), tmp_path / "sph", quiet=True)
    monkeypatch.undo()
    assert compare(["check", "--case", str(PAPER), "--sph", str(tmp_path / "sph"), "--fem", str(tmp_path / "sph")]) == 2
    assert "status 'interrupted'" in capsys.readouterr().err


# --- records: damaged, foreign, no pickles --------------------------------------------------

def test_damaged_and_foreign_records_give_clear_errors(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "summary.json").write_text('{"name": "not ours"}')
    with pytest.raises(RecordError, match="not a run record summary"):
        read_summary(foreign)
    (foreign / "summary.json").write_text('{"method": "sph", "status"')
    with pytest.raises(RecordError, match="damaged summary"):
        read_summary(foreign)
    with pytest.raises(RecordError, match="no history.csv"):
        read_history(foreign)


def test_a_checkpoint_holding_pickled_objects_is_refused(tmp_path):
    """Nothing is unpickled from files: an object array (which only pickle can hold) in a
    checkpoint is a damaged checkpoint, not code to run."""
    with open(tmp_path / "checkpoint.npz", "wb") as fh:
        np.savez(fh, x=np.array([{"evil": 1}], dtype=object))
    with pytest.raises(RecordError, match="damaged or foreign checkpoint"):
        read_checkpoint(tmp_path)


# --- a run killed outright ------------------------------------------------------------------

@pytest.mark.integration
def test_sigkill_leaves_no_complete_record_and_make_reruns_the_step(tmp_path):
    """SIGKILL the FEM run of `make` after its first periodic checkpoint: the record there
    must not claim "complete" and the stamp must be absent, so `make` runs the step again;
    resuming the killed run's checkpoint gives the same records as that rerun."""
    runs = tmp_path / "runs"
    make = ["make", "-s", "-C", str(ROOT), f"RUNS={runs}", "FEM_ARGS=--t-end 6 --quiet --checkpoint-every 150",
            f"{runs}/fem.done"]
    proc = subprocess.Popen(make, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    record = runs / "fem"
    deadline = time.time() + 120
    while not (record / "summary.json").exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.time() < deadline, "no checkpoint within 120 s"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed = read_summary(record)
    assert killed["status"] == "interrupted" and "checkpoint" in killed
    assert not (runs / "fem.done").exists()

    (tmp_path / "resumed").mkdir()
    os.replace(record, tmp_path / "resumed" / "fem")
    resume = subprocess.run([sys.executable, "-m", "reference_fem", "run", str(PAPER), "--out",
                             str(tmp_path / "resumed" / "fem"), "--t-end", "6", "--quiet", "--resume"],
                            cwd=ROOT, capture_output=True, text=True)
    assert resume.returncode == 0, resume.stderr

    rerun = subprocess.run(make, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr
    assert (runs / "fem.done").exists() and read_summary(record)["status"] == "complete"
    assert list(runs.glob(".fem.*")) == []          # the killed run's work directories are gone
    _same_fem = filecmp.cmp(record / "history.csv", tmp_path / "resumed" / "fem" / "history.csv", shallow=False)
    assert _same_fem

"""Studies on Dask distributed (studies/, design §8): a declared study runs as real solver
processes on worker processes, is cached, survives a failing run, and runs through a
scheduler started apart from it."""
from __future__ import annotations

import contextlib
import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from impact.case import load_case
from impact.reading import read_summary
from studies.spec import StudyError, load_study

from .conftest import PAPER, ROOT, signal_at_step

# Whole runs, clusters or a browser: `make test`, not `make test-fast`.
pytestmark = pytest.mark.integration

BIN = Path(sys.executable).parent


def _study(tmp_path, body, name="study.toml"):
    path = tmp_path / name
    path.write_text(f'base = "{PAPER}"\n' + body)
    return path


def _run_study(path, out, *extra):
    return subprocess.run([sys.executable, "-m", "studies", "run", str(path), "--out", str(out), "--quiet", *extra],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


def _start_study(path, out, *extra):
    """`studies run` started in the background (stdout and stderr to pipes); the caller waits."""
    return subprocess.Popen([sys.executable, "-m", "studies", "run", str(path), "--out", str(out), "--quiet", *extra],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _table(out):
    with open(out / "study.csv", newline="") as fh:
        return list(csv.DictReader(fh))


TWO_BY_TWO = '''solvers = ["sph"]
t_end = "0.05 us"
[factors]
"sph.h_factor" = [1.2, 1.3]
"material.pressure_cutoff" = ["0 Mbar", "-1 Mbar"]
'''


ONE_BY_TWO = '''solvers = ["sph"]
t_end = "0.05 us"
[factors]
"sph.h_factor" = [1.2, 1.3]
'''


def test_a_2x2_study_runs_on_a_local_cluster_and_a_second_invocation_runs_nothing(tmp_path):
    """The full factorial (2 × 2 = 4 SPH runs) on a LocalCluster of two worker processes:
    one row per run with its factor levels, status and metrics, each record the solver's
    own for exactly that case (its case hash is the one the case loader gives for those
    options: the record contract); then the same command again reuses every record
    (same case hash, same solver code) and rewrites none; and a record made by other code runs
    again."""
    study = _study(tmp_path, TWO_BY_TWO)
    out = tmp_path / "out"
    first = _run_study(study, out, "--workers", "2")
    assert first.returncode == 0, first.stderr
    assert "4 ran, 0 reused, 0 lost, 0 retried" in first.stdout
    rows = _table(out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"complete"}
    levels = {(r["sph.h_factor"], r["material.pressure_cutoff"]) for r in rows}
    assert levels == {(h, p) for h in ("1.2", "1.3") for p in ("0 Mbar", "-1 Mbar")}
    for r in rows:
        s = read_summary(out / r["record"])
        case = load_case(PAPER, {"sph.h_factor": float(r["sph.h_factor"]),
                                 "material.pressure_cutoff": r["material.pressure_cutoff"], "sph.t_end": "0.05 us"})
        assert s["case_hash"] == case.hash("sph") and s["t_reached"] == pytest.approx(0.05)
        assert float(r["cpu_s"]) > 0 and float(r["peak_rss_mb"]) > 0
        assert r["p8.ur"] != "" and r["p8.vr"] != ""
    assert (out / "study.md").read_text().startswith("## Mesh versus particle")
    for name in ("study_convergence.png", "study_sensitivity.png", "study_tradeoff.png"):
        assert (out / "figures" / name).stat().st_size > 0
    stamps = {r["record"]: (out / r["record"] / "history.csv").stat().st_mtime_ns for r in rows}

    second = _run_study(study, out)
    assert second.returncode == 0, second.stderr
    assert "0 ran, 4 reused, 0 lost, 0 retried" in second.stdout
    assert stamps == {r["record"]: (out / r["record"] / "history.csv").stat().st_mtime_ns for r in _table(out)}

    # The cache key is the case hash and the fingerprint of the solver's code: a record whose
    # stamp names other code runs again, the other three are reused.
    from studies.execute import STAMP
    from studies.worker import source_fingerprint

    for r in rows:
        assert json.loads((out / r["record"] / STAMP).read_text())["source"] == source_fingerprint("sph")
    (out / rows[0]["record"] / STAMP).write_text(json.dumps({"source": "other code"}))
    third = _run_study(study, out, "--workers", "1")
    assert third.returncode == 0 and "1 ran, 3 reused" in third.stdout, third.stdout + third.stderr


def test_a_failing_run_is_recorded_and_the_others_complete(tmp_path):
    """One level makes the FEM fail (an energy limit no run can keep): its row says
    "failed" with the solver's diagnosis, and the other run of the study completes."""
    study = _study(tmp_path, '''solvers = ["fem"]
t_end = "0.3 us"
[factors]
"fem.max_energy_error" = [1e-15, 0.05]
''')
    out = tmp_path / "out"
    res = _run_study(study, out, "--workers", "2")
    assert res.returncode == 0, res.stderr
    rows = {r["fem.max_energy_error"]: r for r in _table(out)}
    assert rows["1e-15"]["status"] == "failed" and "fem.max_energy_error" in rows["1e-15"]["message"]
    assert rows["0.05"]["status"] == "complete"
    assert "failed" in (out / "study.md").read_text()      # the "where each method fails" table


@contextlib.contextmanager
def _scheduler_and_two_workers(tmp_path, nanny=True):
    """A Dask scheduler and two one-thread workers, each its own process over TCP
    (`dask scheduler`, `dask worker`); yields (address, worker processes)."""
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    workers = []
    try:
        for _ in range(300):
            if sched_file.exists() and sched_file.stat().st_size > 0:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://")
        for k in range(2):
            work = tmp_path / f"worker{k}"
            work.mkdir()
            workers.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1",
                                             "--no-dashboard", "--local-directory", str(work),
                                             *([] if nanny else ["--no-nanny"])],
                                            cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        procs += workers
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, workers
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_study_runs_through_a_scheduler_and_two_workers_over_tcp(tmp_path):
    """A scheduler and two workers started apart from the study, reached with
    --scheduler tcp://…: the runs go to those workers and their records come back to the
    client (the workers write nothing under --out). The workers have no nanny here (two
    processes fewer to start); the LocalCluster tests run workers under nannies."""
    with _scheduler_and_two_workers(tmp_path, nanny=False) as (address, _):
        study = _study(tmp_path, '''solvers = ["sph", "fem"]
t_end = "0.05 us"
[factors]
"material.pressure_cutoff" = ["0 Mbar"]
''')
        out = tmp_path / "out"
        res = _run_study(study, out, "--scheduler", address)
        print(res.stdout, res.stderr)
        assert res.returncode == 0, res.stderr
        rows = _table(out)
        assert len(rows) == 2 and {r["status"] for r in rows} == {"complete"}
        tasks = json.loads((out / "tasks.json").read_text())
        assert {t["outcome"] for t in tasks.values()} == {"recorded"}


def test_a_worker_killed_mid_run_loses_only_its_task(tmp_path):
    """Two FEM runs of a few seconds, one on each of two workers; one worker is killed (SIGKILL)
    while both run. Dask runs the lost task again on the other worker, so both rows end
    complete, and the study says which run was retried (tasks.json: worker_deaths)."""
    from distributed import Client

    with _scheduler_and_two_workers(tmp_path, nanny=False) as (address, workers):
        study = _study(tmp_path, '''solvers = ["fem"]
t_end = "2 us"
[factors]
"fem.element_size" = ["0.005 cm", "0.0052 cm"]
''')
        out = tmp_path / "out"
        proc = subprocess.Popen([sys.executable, "-m", "studies", "run", str(study), "--out", str(out), "--quiet",
                                 "--scheduler", address], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        with Client(address, timeout=30) as client:
            for _ in range(600):   # until each worker runs one task
                busy = [w for w, keys in client.processing().items() if keys]
                if len(busy) == 2:
                    break
                time.sleep(0.05)
            assert len(busy) == 2
        time.sleep(1.0)
        workers[0].kill()
        stdout, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr
        rows = _table(out)
        assert {r["status"] for r in rows} == {"complete"}
        tasks = json.loads((out / "tasks.json").read_text())
        assert sorted(t.get("worker_deaths", 0) for t in tasks.values()) == [0, 1]
        assert "1 retried after a worker died" in stdout


@pytest.mark.parametrize("body, words", [
    ('solvers = ["sph"]\n[factors]\n"sph.resolutoin" = [1, 2]\n', "'sph.resolutoin' is not a case key"),
    ('solvers = ["sph", "lbm"]\n', "key 'solvers' has value"),
    ('solvers = ["sph"]\n[factors]\n"sph.resolution" = [1, -2]\n', "sph.resolution"),
    ('solvers = ["sph"]\ncolour = "red"\n', "unknown key 'colour'"),
    ('solvers = ["fem"]\n[factors]\n"fem.t_end" = ["1 us"]\n', "the study's key 't_end'")])
def test_a_bad_study_file_is_refused_before_anything_runs(tmp_path, body, words):
    """design §10 for studies: every run's case is resolved before the first is submitted, and
    an error names the key, the value and what is allowed (exit 2, nothing written)."""
    path = _study(tmp_path, body)
    with pytest.raises(StudyError, match=words.replace("(", r"\(")):
        load_study(path)
    res = _run_study(path, tmp_path / "out")
    assert res.returncode == 2 and words.split("'")[0] in res.stderr and not (tmp_path / "out").exists()


@pytest.mark.parametrize("body, words", [
    ('[one_at_a_time]\nrow = { "sph.kernal" = "cubic_spline" }\n', "'sph.kernal' is not a case key"),
    ('[one_at_a_time]\nrow = { "sph.kernel" = "quartic" }\n', "sph.kernel"),
    ('[one_at_a_time]\nrow = 3\n', "row 'row' has value 3"),
    ('[one_at_a_time]\nh_1.5 = { "sph.h_factor" = 1.5 }\n', "quote row names"),
    ('solvers = ["fem"]\n[one_at_a_time]\nrow = { "sph.kernel" = "cubic_spline" }\n', "apply to none")])
def test_a_bad_one_at_a_time_row_is_refused_before_anything_runs(tmp_path, body, words):
    """design §10 for the sensitivity design: a row's keys and values are checked as factors
    are, with the row named (exit 2)."""
    path = _study(tmp_path, body)
    with pytest.raises(StudyError, match=words):
        load_study(path)
    res = _run_study(path, tmp_path / "out")
    assert res.returncode == 2 and "row" in res.stderr


def test_one_at_a_time_rows_change_only_their_keys_and_run_where_they_apply():
    """The paper study's design (studies/paper.toml): the 3 × 2 factorial per method, then each
    sensitivity row, whose resolved case differs from the base case in exactly the row's keys
    (and the study's end time); a row of model keys runs for both methods, a row of `sph.*`
    keys for the SPH only (the applies-to rule of the study file)."""
    study = load_study(ROOT / "studies" / "paper.toml")
    specs = study.runs()
    factorial = [s for s in specs if not s.row]
    # The SPH family's three levels; the FEM's one run is the case's own mesh (the FEM levels
    # are the mesh reference's, studies/reference.toml).
    assert sorted(s.solver for s in factorial) == ["fem"] + ["sph"] * 3
    base = load_case(PAPER).to_dict()["values"]
    for spec in (s for s in specs if s.row):
        values = study.case_of(spec).to_dict()["values"]
        # The end time resolves the snapshot list too (the times past it are dropped).
        changed = {k for k, v in values.items() if v != base[k]} - {f"{spec.solver}.snapshots"}
        assert changed == {k for k, _ in spec.levels} | {f"{spec.solver}.t_end"}, spec.row
    rows = {(s.row, s.solver) for s in specs if s.row}
    assert {("tension", "fem"), ("bilateral_wall", "fem"), ("tension", "sph")} <= rows
    assert not any(solver == "fem" and row.startswith(("av_", "kernel_", "control_")) for row, solver in rows)


CONTROL_ROWS = """solvers = ["sph"]
[one_at_a_time]
control_tension_res1 = { "material.pressure_cutoff" = -inf }
control_wide_res1 = { "sph.h_factor" = 1.5 }
control_c0_90_res1 = { "material.eos.C" = "0.48474 cm/us" }
"""
GOOD_CONTROLS = """[controls]
tension = { kind = "model", must_fail = ["validation.p8.ur"] }
wide = { kind = "discretisation", must_fail = "any" }
"c0_90" = { kind = "model", must_fail = [], sweep = { key = "material.eos.C", factor = 0.9 } }
"""


@pytest.mark.parametrize("controls, words", [
    (GOOD_CONTROLS.replace('wide = { kind = "discretisation", must_fail = "any" }\n', ""),
     "control(s) wide are not declared"),
    (GOOD_CONTROLS.replace('tension = { kind = "model"', 'tension = { kind = "discretisation"'),
     "changes the model key(s) material.pressure_cutoff"),
    (GOOD_CONTROLS.replace('wide = { kind = "discretisation"', 'wide = { kind = "model"'), "changes no model key"),
    (GOOD_CONTROLS.replace("factor = 0.9", "factor = 0.8"), "declares the factor 0.8"),
    (GOOD_CONTROLS.replace('must_fail = "any"', 'must_fail = "some"'), "key 'must_fail' has value 'some'"),
    (GOOD_CONTROLS + 'ghost = { kind = "model", must_fail = [] }\n', "'ghost' has no rows")])
def test_a_control_is_declared_with_what_it_must_get_before_it_runs(tmp_path, controls, words):
    """studies/spec.py [controls]: every control's rows are declared, a model control changes a
    model key and a discretisation control none, a sweep's rows set the factor it declares; each
    refusal names the row or the key, before anything runs. The good declaration loads."""
    good = load_study(_study(tmp_path, CONTROL_ROWS + GOOD_CONTROLS, "good.toml"))
    assert dict(good.controls)["tension"] == {"kind": "model", "must_fail": ["validation.p8.ur"]}
    with pytest.raises(StudyError, match=words.replace("(", r"\(").replace(")", r"\)")):
        load_study(_study(tmp_path, CONTROL_ROWS + controls))


def test_the_solvers_code_fingerprints_differ():
    """The cache key's code part (studies/worker.py: source_fingerprint) is each solver's own
    package with impact/ and its libraries: the SPH's and the FEM's differ, so a change to one
    solver reruns only its records (the rerun itself: the 2×2 study test)."""
    from studies.worker import source_fingerprint

    assert source_fingerprint("sph") != source_fingerprint("fem")
    assert source_fingerprint("sph") == source_fingerprint("sph")


def test_the_report_reads_its_levels_and_sensitivity_rows_from_the_study(tmp_path, capsys):
    """One path from runs to tables: with --study, the runs table, the checks and the
    sensitivity table are built from the study's records as its study.csv lists them
    (the factorial's runs of the case's model; the one-at-a-time rows), and a study with two
    runs of the case's model at one spacing is refused (exit 2), as its levels would be
    ambiguous."""
    from comparisons.__main__ import main as compare

    twice = _study(tmp_path, 'solvers = ["sph"]\nt_end = "0.05 us"\n[factors]\n"sph.h_factor" = [1.2, 1.3]\n',
                   name="twice.toml")
    twice_run = _start_study(twice, tmp_path / "twice", "--workers", "1")    # beside the first: they share nothing
    study = _study(tmp_path, 'solvers = ["sph", "fem"]\nt_end = "0.05 us"\n[factors]\n'
                             '"fem.element_size" = ["0.04 cm", "0.02 cm"]\n'
                             '"material.pressure_cutoff" = ["0 Mbar", -inf]\n'
                             '[one_at_a_time]\nkernel_cubic = { "sph.kernel" = "cubic_spline" }\n')
    out = tmp_path / "study"
    assert _run_study(study, out, "--workers", "2").returncode == 0
    rows = _table(out)
    default_model = [r for r in rows if not r["row"] and r["material.pressure_cutoff"] != "-inf"]
    long_sph = out / next(r["record"] for r in default_model if r["solver"] == "sph")
    report = tmp_path / "report"
    assert compare(["report", "--case", str(PAPER), "--sph", str(long_sph), "--study", str(out),
                    "--out", str(report)]) == 0, capsys.readouterr().err
    md = (report / "report.md").read_text()
    runs_table = md.split("## Runs")[1].split("## Checks")[0]
    for r in default_model:                       # every level of the case's model, by its record
        assert f"`{out / r['record']}`" in runs_table
    for r in rows:                                # and no run of the tension model among them
        if r["material.pressure_cutoff"] == "-inf" and not r["row"]:
            assert r["record"] not in runs_table
    sens = md.split("## Sensitivity")[1].split("## ")[0]
    assert "| kernel_cubic | sph.kernel = cubic_spline | complete |" in sens
    capsys.readouterr()
    compare(["check", "--case", str(PAPER), "--sph", str(long_sph), "--study", str(out)])
    checked = capsys.readouterr().out
    assert "FEM (114 elements), study" in checked and "FEM (456 elements), study" in checked

    assert twice_run.wait(timeout=600) == 0, twice_run.stderr.read()
    assert compare(["report", "--case", str(PAPER), "--sph", str(long_sph), "--study", str(tmp_path / "twice"),
                    "--out", str(tmp_path / "r2")]) == 2
    assert "one per spacing" in capsys.readouterr().err


def test_the_installed_command_runs_a_bundled_case_from_any_directory(tmp_path):
    """`jetbench run sph paper --out D` outside the checkout: the case is the bundled copy of
    cases/paper.toml (same case hash as the checkout's file)."""
    res = subprocess.run([str(BIN / "jetbench"), "run", "sph", "paper", "--out", "D", "--t-end", "0.05", "--quiet"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    s = read_summary(tmp_path / "D")
    assert s["status"] == "complete"
    assert s["case_hash"] == load_case(PAPER, {"sph.t_end": 0.05}).hash("sph")


def test_an_interrupted_record_is_resumed_by_the_study(tmp_path, monkeypatch):
    """A study finds one of its records interrupted (SIGINT at step 30, with its checkpoint)
    and resumes it instead of starting again: the record travels to the worker, which runs
    `--resume`, and comes back complete, resumed from that step."""
    import sph.run as module

    from studies.execute import STAMP, STUDY_MARKER, record_dir
    from studies.worker import source_fingerprint

    study_path = _study(tmp_path, '''solvers = ["sph"]
t_end = "0.6 us"
[factors]
"material.pressure_cutoff" = ["0 Mbar"]
''')
    study = load_study(study_path)
    (spec,) = study.runs()
    out = tmp_path / "out"
    rec = record_dir(out, spec)
    signal_at_step(monkeypatch, 30, signal.SIGINT)
    cut = module.run(study.case_of(spec), rec, quiet=True)
    monkeypatch.undo()
    assert cut["status"] == "interrupted" and (rec / "checkpoint.npz").exists()
    # As the client leaves a record that comes back: with the fingerprint of the code that made it,
    # in a directory it has claimed as its study's.
    (rec / STAMP).write_text(json.dumps({"source": source_fingerprint("sph")}))
    (out / STUDY_MARKER).write_text(json.dumps({"study": study.name}))

    res = _run_study(study_path, out, "--workers", "1")
    assert res.returncode == 0, res.stderr
    s = read_summary(rec)
    assert s["status"] == "complete" and s["resumed_from_step"] == 30
    assert [r["status"] for r in _table(out)] == ["complete"]


def test_a_study_whose_end_time_grows_extends_its_records(tmp_path):
    """The case hash leaves out the end time: a second invocation with a later t_end extends
    each complete record (plan action "resume") instead of running it again, and the
    extended history equals that of a study run to the later end from the start."""
    body = 'solvers = ["sph"]\nt_end = "{}"\n[factors]\n"material.pressure_cutoff" = ["0 Mbar"]\n'
    out, fresh = tmp_path / "out", tmp_path / "fresh"
    # The same study (its name is the file's stem) with its t_end edited: only the study's
    # own directory may be taken up again (design §6, its marker).
    (tmp_path / "later").mkdir()
    later = _study(tmp_path, body.format("0.1 us"), name="later/study.toml")
    # The study run to the later end from the start, beside the first (they share nothing).
    from_start = _start_study(later, fresh, "--workers", "1")
    assert _run_study(_study(tmp_path, body.format("0.05 us")), out, "--workers", "1").returncode == 0
    res = _run_study(later, out, "--workers", "1")
    assert res.returncode == 0 and "1 ran, 0 reused" in res.stdout, res.stdout + res.stderr
    (row,) = _table(out)
    s = read_summary(out / row["record"])
    assert s["status"] == "complete" and s["t_end"] == pytest.approx(0.1) and s["resumed_from_step"] > 0
    assert from_start.wait(timeout=600) == 0, from_start.stderr.read()
    (row_fresh,) = _table(fresh)
    assert (out / row["record"] / "history.csv").read_bytes() == (fresh / row_fresh["record"] / "history.csv").read_bytes()


# --- one study per --out, Ctrl-C, and the cluster path's safety ---------------------------------

def test_two_studies_into_one_out_the_second_is_refused(tmp_path):
    """Two real `studies run` processes into one --out: while the first holds the directory's
    lock, the second exits 2 naming the first's pid, and runs nothing; the first completes."""
    study = _study(tmp_path, ONE_BY_TWO)
    out = tmp_path / "out"
    first = subprocess.Popen([sys.executable, "-m", "studies", "run", str(study), "--out", str(out), "--quiet",
                              "--workers", "1"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lock = tmp_path / ".out.jetbench-lock"
    deadline = time.time() + 120
    while not lock.exists():
        assert first.poll() is None and time.time() < deadline, first.communicate()
        time.sleep(0.05)
    second = _run_study(study, out, "--workers", "1")
    print(second.stderr)
    assert second.returncode == 2 and f"is being written by another study (pid {first.pid} on host" in second.stderr
    assert "Traceback" not in second.stderr and second.stderr.count("\n") == 1
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    assert "2 ran, 0 reused" in stdout and len(_table(out)) == 2


def test_a_users_tasks_json_or_another_studys_directory_is_not_this_studys(tmp_path):
    """Data loss 3 of issue 40: a user's tasks.json made a directory a study (its study.csv
    overwritten, tasks.json merged, then a traceback), and a study run into another study's
    directory replaced its table. Only the marker a study writes makes a directory a study's,
    and only this study's: exit 2, one line, every byte kept."""
    mine = tmp_path / "X"
    mine.mkdir()
    (mine / "tasks.json").write_text('{"my":"todo"}')
    (mine / "study.csv").write_text("a,b\n")
    other = tmp_path / "other"
    other.mkdir()
    (other / ".jetbench-study").write_text('{"study": "another"}\n')
    (other / "study.csv").write_text("their,table\n")
    before = {p: p.read_bytes() for d in (mine, other) for p in d.iterdir()}
    study = _study(tmp_path, TWO_BY_TWO)
    for out, words in ((mine, "is a directory that no study wrote (it holds study.csv, tasks.json)"),
                       (other, "is study 'another''s directory")):
        res = _run_study(study, out)
        assert res.returncode == 2 and words in res.stderr, res.stderr
        assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1
    assert {p: p.read_bytes() for d in (mine, other) for p in d.iterdir()} == before


@pytest.mark.parametrize("text, words", [('{"sph/a": {"outcome": "rec', "is damaged (JSONDecodeError"),
                                         ('["a list"]', "is not a study's task list (not a JSON object)"),
                                         ('{"sph/a": 3}', "is not a study's task list (entry 'sph/a' is int)")],
                         ids=["cut", "list", "entry"])
def test_a_damaged_task_list_is_refused_and_kept(tmp_path, text, words):
    """Issue 40, 11: a cut tasks.json gave a JSONDecodeError traceback on every later run. It is
    checked on read: exit 2 with one line naming it, and the directory keeps its bytes."""
    out = tmp_path / "out"
    out.mkdir()
    (out / ".jetbench-study").write_text('{"study": "study"}\n')
    (out / "tasks.json").write_text(text)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    res = _run_study(_study(tmp_path, TWO_BY_TWO), out)
    assert res.returncode == 2 and words in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_study_out_that_no_study_wrote_is_refused(tmp_path):
    """A user's directory as --out: exit 2 naming what is there, and nothing written into it."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    res = _run_study(_study(tmp_path, TWO_BY_TWO), out)
    assert res.returncode == 2 and "is a directory that no study wrote (it holds notes.txt)" in res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_ctrl_c_stops_a_study_cleanly_and_a_rerun_resumes_its_runs(tmp_path):
    """SIGINT to the study's process group, as a terminal's Ctrl-C sends it, while its first
    run is in its time loop (one worker, two runs of the paper case of about 3 s each): exit
    130, no traceback from any process, the run in flight ends "interrupted" with its
    checkpoint in DIR, the other is not started; the same command again resumes the first
    (from its step) and runs the second."""
    study = _study(tmp_path, '''solvers = ["sph"]
t_end = "7 us"
[factors]
"sph.h_factor" = [1.2, 1.3]
''')
    out, scratch = tmp_path / "out", tmp_path / "scratch"
    scratch.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "studies", "run", str(study), "--out", str(out), "--quiet",
                             "--workers", "1"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, TMPDIR=str(scratch)), start_new_session=True)
    deadline = time.time() + 180
    # The run's t = 0 snapshot is written in its first step: it is in its time loop.
    while not list(scratch.glob("jetbench-task-*/.record.jetbench-partial-*/snapshots/snapshot_000.vtu")):
        assert proc.poll() is None and time.time() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    print(stderr)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "stopped by SIGINT; 1 run(s) interrupted" in stderr
    tasks = json.loads((out / "tasks.json").read_text())
    assert sorted(t["outcome"] for t in tasks.values()) == ["not started", "recorded"]
    (rec,) = [out / "runs" / k for k, t in tasks.items() if t["outcome"] == "recorded"]
    s = read_summary(rec)
    assert s["status"] == "interrupted" and (rec / "checkpoint.npz").exists()
    again = _run_study(study, out, "--workers", "1")
    assert again.returncode == 0, again.stderr
    assert "1 to resume, 1 to run" in again.stderr or "2 ran" in again.stdout
    assert read_summary(rec)["resumed_from_step"] == s["steps"]
    assert {r["status"] for r in _table(out)} == {"complete"}


@pytest.mark.parametrize("address, words", [
    ("tcp://127.0.0.1:9", "--scheduler tcp://127.0.0.1:9: cannot connect"),
    ("nonsense://x:1", "--scheduler nonsense://x:1: cannot connect")])
def test_an_unreachable_or_malformed_scheduler_is_one_line_and_exit_2(tmp_path, address, words):
    # A 1 s wait for the answer keeps the test short; the default is 10 s.
    res = _run_study(_study(tmp_path, TWO_BY_TWO), tmp_path / "out", "--scheduler", address, "--connect-timeout", "1")
    assert res.returncode == 2 and words in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and res.stderr.strip().count("\n") == 0, res.stderr


def test_a_peer_that_takes_the_connection_and_never_answers_cannot_hang_a_study(tmp_path):
    """Issue 40, 12: a listener that accepts and never replies kept `--connect-timeout 5` hanging
    past 150 s. The timeout bounds the whole handshake: exit 2 with one line naming the address,
    within the timeout and its grace (HANDSHAKE_GRACE_S = 3 s) plus the start of Python."""
    import socket

    from studies.execute import HANDSHAKE_GRACE_S

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    address = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    start = time.monotonic()
    try:
        res = _run_study(_study(tmp_path, TWO_BY_TWO), tmp_path / "out", "--scheduler", address,
                         "--connect-timeout", "2")
    finally:
        listener.close()
    took = time.monotonic() - start
    assert res.returncode == 2 and f"--scheduler {address}: no Dask scheduler answered within 2 s" in res.stderr
    assert res.stderr.strip().count("\n") == 0 and "Traceback" not in res.stderr, res.stderr
    assert took < 2 + HANDSHAKE_GRACE_S + 30, took        # 30 s: Python, Dask's import, a loaded machine


def test_the_cluster_path_warns_of_plain_tcp_and_takes_tls_settings(tmp_path):
    """A plain tcp:// scheduler off the loopback range draws the warning (loopback, and tls://,
    do not); TLS files go into distributed.Security, all three or none; a Dask configuration
    file sets the same."""
    from studies.execute import scheduler_warning, security_of

    assert "unencrypted and unauthenticated" in scheduler_warning("tcp://10.0.0.5:8786")
    assert "unencrypted" in scheduler_warning("192.168.1.7:8786")          # Dask's default protocol is tcp
    for quiet in ("tcp://127.0.0.1:8786", "tcp://localhost:8786", "tcp://[::1]:8786", "tls://10.0.0.5:8786"):
        assert scheduler_warning(quiet) is None, quiet
    pems = {name: tmp_path / f"{name}.pem" for name in ("ca", "cert", "key")}
    for p in pems.values():
        p.write_text("-----BEGIN CERTIFICATE-----\n")
    sec = security_of(str(pems["ca"]), str(pems["cert"]), str(pems["key"]))
    assert sec.tls_ca_file == str(pems["ca"]) and sec.tls_client_cert == str(pems["cert"])
    assert sec.require_encryption
    with pytest.raises(StudyError, match="missing --tls-key"):
        security_of(str(pems["ca"]), str(pems["cert"]), None)
    config = tmp_path / "security.yaml"
    config.write_text(f"distributed:\n  comm:\n    require-encryption: true\n    tls:\n      ca-file: {pems['ca']}\n")
    sec = security_of(config_file=str(config))
    assert sec.require_encryption and sec.tls_ca_file == str(pems["ca"])


def test_the_local_cluster_listens_on_loopback_only():
    """The LocalCluster's scheduler and dashboard bind 127.0.0.1, not every interface."""
    from studies.execute import _cluster

    client, cluster = _cluster(None, 1)
    try:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert client.dashboard_link.startswith("http://127.0.0.1:")
        assert all(addr.startswith("tcp://127.0.0.1:") for addr in client.scheduler_info()["workers"])
    finally:
        client.close()
        cluster.close()


# Scheduling (design §3, "Scheduling"): the longest runs first, and idle cores granted to a
# run when nothing waits.
@pytest.mark.parametrize("share, cores, waiting, executing, granted", [
    (1, 2, 3, 2, 1),     # runs wait for a core: each keeps its share
    (1, 2, 0, 2, 1),     # both cores busy, nothing waits: nothing idle to give
    (1, 2, 0, 1, 2),     # the last run on a 2-core host: both cores
    (1, 16, 0, 3, 5),    # three runs left on 16 cores: 16 // 3 each
    (4, 16, 0, 8, 4),    # a grant never takes a run below its share
])
def test_a_run_is_granted_the_idle_cores_only_when_nothing_waits(share, cores, waiting, executing, granted):
    from studies.worker import threads_to_grant

    assert threads_to_grant(share, cores, waiting, executing) == granted


def _sph_subprocess(out, env_extra, t_end):
    cmd = [sys.executable, "-m", "sph", "run", str(PAPER), "--out", str(out), "--quiet",
           "--set", f"sph.t_end={t_end}", "--set", "sph.snapshots=[0.0]"]
    env = dict(os.environ, OMP_NUM_THREADS="1", **env_extra)
    env.pop("JETBENCH_THREAD_GRANT", None)
    env.update(env_extra)
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


@pytest.mark.integration
def test_a_grant_taken_up_mid_run_leaves_the_record_unchanged(tmp_path):
    """The SPH's sums are split into blocks fixed by the threads the process was started with
    (at least two), so a run started on one of two threads and given the second mid-run
    writes the bytes of a run on one thread throughout (design §3, "Scheduling": a study's records do not
    depend on its scheduling)."""
    from impact.threads import LISTENING_SUFFIX

    grant = tmp_path / "threads"
    grant.write_text("1\n")
    granted = _sph_subprocess(tmp_path / "granted", {"NUMBA_NUM_THREADS": "2", "JETBENCH_THREAD_GRANT": str(grant)}, 5.0)
    listening = Path(str(grant) + LISTENING_SUFFIX)
    deadline = time.monotonic() + 120
    while not listening.exists() and granted.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert listening.exists(), granted.stderr.read().decode()
    grant.write_text("2\n")
    granted.send_signal(signal.SIGUSR1)
    assert granted.wait(timeout=300) == 0, granted.stderr.read().decode()
    plain = _sph_subprocess(tmp_path / "plain", {"NUMBA_NUM_THREADS": "1"}, 5.0)
    assert plain.wait(timeout=300) == 0, plain.stderr.read().decode()
    s = read_summary(tmp_path / "granted")
    assert s["status"] == "complete" and s["thread_grants"] == [1, 2]
    assert "thread_grants" not in read_summary(tmp_path / "plain")
    assert (tmp_path / "granted" / "history.csv").read_bytes() == (tmp_path / "plain" / "history.csv").read_bytes()


def test_a_run_measured_before_is_ordered_by_its_measurement_scaled_to_the_end_time():
    """A study orders its runs by the CPU seconds their last run measured (tasks.json), scaled
    by the end time, before any estimate; without one, by the solver's estimate."""
    from impact.host import estimated_cpu_s
    from studies.execute import expected_cpu_s

    case = load_case(PAPER, {"sph.t_end": 20.0})
    assert expected_cpu_s(case, "sph", {"cpu_s": 30.0, "t_reached": 10.0}) == pytest.approx(60.0)
    assert expected_cpu_s(case, "sph", None) == estimated_cpu_s(case, "sph")


def test_the_longest_run_starts_first_and_is_given_the_core_the_others_leave(tmp_path):
    """Two runs on two single-thread workers: the resolution-2 run (expected 8 times the
    other's work) starts first; when the short one ends nothing waits, so the worker grants
    the long one the idle core (design §3, "Scheduling"), which its summary records."""
    from studies.worker import host_cores

    study = _study(tmp_path, '''solvers = ["sph"]
t_end = "2 us"
[factors]
"sph.resolution" = [1, 2]
''')
    out = tmp_path / "out"
    done = _run_study(study, out, "--workers", "2")
    assert done.returncode == 0, done.stderr
    tasks = json.loads((out / "tasks.json").read_text())
    long_key = next(k for k in tasks if "resolution=2" in k)
    cores = min(2, host_cores())
    assert tasks[long_key]["threads"] == 1 and tasks[long_key]["threads_most"] == cores, tasks[long_key]
    summary = read_summary(out / next(r["record"] for r in _table(out) if r["sph.resolution"] == "2"))
    assert summary["thread_grants"] == ([1, 2] if cores == 2 else [1])


def test_a_resumed_runs_cost_is_summed_over_its_sittings():
    """The record contract (impact/records.py sums a resumed record's wall_s): the study's
    wall and CPU seconds of a resumed run are those of every sitting, and not known (None)
    when an earlier sitting's were not kept, never the last sitting's alone."""
    from studies.execute import with_earlier_sittings

    last = {"cpu_s": 400.0, "wall_s": 230.0, "returncode": 0}
    first = {"cpu_s": 3000.0, "wall_s": 1600.0, "outcome": "recorded"}
    whole = with_earlier_sittings(last, first)
    assert (whole["cpu_s"], whole["wall_s"], whole["sittings"]) == (3400.0, 1830.0, 2)
    third = with_earlier_sittings(last, dict(whole, outcome="recorded"))
    assert (third["cpu_s"], third["sittings"]) == (3800.0, 3)
    unknown = with_earlier_sittings(last, None)
    assert unknown["cpu_s"] is None and unknown["wall_s"] is None and not isinstance(unknown["sittings"], int)


def test_a_hand_edited_study_table_is_refused_by_its_readers(tmp_path):
    """Issue 40, silent wrong answers 10: a record path `../../OTHER` was read as a level from
    outside the study, a deleted row silently dropped its level, a renamed header gave a
    KeyError traceback. The readers (comparisons/report/study_section.py: load) check the table against
    the record list study.json keeps: each is a ValueError naming the file."""
    import json

    from comparisons.report.study_section import load

    study = tmp_path / "s"
    study.mkdir()
    records = ["runs/sph/a", "runs/sph/b"]
    (study / "study.json").write_text(json.dumps({"factors": {"sph.resolution": [1, 2]}, "metrics": ["p8.ur"],
                                                  "records": records}))
    header = "solver,status,record,row,sph.resolution,spacing_cm,p8.ur\n"
    rows = ["sph,complete,runs/sph/a,,1,0.04,0.06\n", "sph,complete,runs/sph/b,,2,0.02,0.061\n"]
    (study / "study.csv").write_text(header + "".join(rows))
    assert list(load(study)[0]["record"]) == records            # the table as written loads
    for text, words in ((header + rows[0] + rows[1].replace("runs/sph/b", "../../OTHER"), "is outside the study"),
                        (header + rows[0], "missing runs/sph/b"),
                        (header + "".join(rows) + rows[1], "a row repeated"),
                        (header.replace("spacing_cm", "spacing") + "".join(rows), "lacks the column(s) spacing_cm")):
        (study / "study.csv").write_text(text)
        with pytest.raises(ValueError, match=re.escape(words)):
            load(study)


@pytest.mark.parametrize("statuses", [("lost", "lost"), ("complete", "unreadable")], ids=["all-lost", "cut-history"])
def test_the_study_section_reads_a_table_of_lost_or_unreadable_runs(tmp_path, statuses):
    """Issue 40, 11: a study whose tasks were all lost, or whose reused record had a cut history
    (its row "unreadable", studies/table.py), crashed the report's study section with a pandas
    ValueError. The section says how many runs are usable and reports no level it cannot read."""
    import json

    from comparisons.vv.checks import load_tolerances
    from comparisons.report.study_section import section

    study = tmp_path / "s"
    study.mkdir()
    (study / "study.json").write_text(json.dumps({"name": "s", "solvers": ["sph"], "metrics": ["p8.ur"],
                                                  "factors": {"sph.resolution": [1, 2]}, "one_at_a_time": {},
                                                  "records": ["runs/sph/a", "runs/sph/b"]}))
    rows = [f"sph,{st},runs/sph/{name},,{k},{'0.04' if st == 'complete' else ''},1,1,"
            f"{'0.06' if st == 'complete' else ''},\n" for st, name, k in zip(statuses, "ab", (1, 2))]
    (study / "study.csv").write_text("solver,status,record,row,sph.resolution,spacing_cm,cpu_s,wall_s,p8.ur,message\n"
                                     + "".join(rows))
    lines, _ = section(study, load_tolerances()["convergence"], tmp_path / "figures")
    text = "\n".join(lines)
    assert "fewer than two usable spacings" in text
    assert text.split("\n")[2].startswith("2 runs")             # every row counted, none read as a level

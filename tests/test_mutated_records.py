"""Records mutated field by field, as a fuzzer would (design §10, "validated when read").

A checkpoint, a history, a summary, a study table and a study's tasks.json are each changed in
one field: an entry deleted, retyped, made non-finite, out of its range or of another shape; a
row deleted, repeated, swapped or cut; a cell or a header changed. Every reader either reads
the result or refuses it with its own error (RecordError, StudyError, or ValueError for a
study table) in one line naming the file: never another exception, which the user would meet
as a traceback. A refusal leaves the record byte for byte as it was. A mutation that breaks an
invariant the contract states (a required entry gone, a non-finite or out-of-range value, a
row lost or added) is always refused: the property that could fail, not only "no traceback".

Examples per CI run: MAX_EXAMPLES below for each of the five properties (hypothesis'
database off, so every run draws afresh).
"""
from __future__ import annotations

import copy
import json
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from impact.case import load_case
from impact.contract import CHECKPOINT, SUMMARY_KEYS, SUMMARY_TYPES, UNDEFINED_ALLOWED, RecordError
from impact.reading import read_checkpoint, read_summary

from studies.execute import TASK_FIELDS

from .conftest import PAPER, signal_at_step

# 1,800 mutated records (and 20 tables the section renders), about 40 s of CPU: `make test`, not the edit loop of `make test-fast`.
pytestmark = pytest.mark.integration

# A reader takes milliseconds per example: 300 examples of each of the six properties cost
# about 30 s of CPU (measured on this project's 2-core machine), and draw every field of
# each file several times over (a checkpoint has 40 entries, a history 164 columns). 3000
# each passed too, before this was committed.
MAX_EXAMPLES = 300
FUZZ = settings(max_examples=MAX_EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])

# The run the mutations start from: the paper case to 0.5 µs (36 steps, 2 history rows a
# step's cadence apart, the 0 µs and end snapshots), interrupted at step 20 for the resume
# readers, and complete for the comparisons' readers.
T_END = 0.5
CASE = load_case(PAPER, {"sph.t_end": T_END})


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    import sph.run as module

    root = tmp_path_factory.mktemp("records")
    module.run(CASE, root / "complete", quiet=True)
    with pytest.MonkeyPatch.context() as mp:
        signal_at_step(mp, 20, signal.SIGINT)
        module.run(CASE, root / "interrupted", quiet=True)
    assert read_summary(root / "complete")["status"] == "complete"
    assert read_summary(root / "interrupted")["status"] == "interrupted"
    return root


def _tree(path: Path) -> dict:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _resume_writer(out: Path, solver_run):
    """The record writer a `--resume` of CASE into `out` opens: every check a resume makes of
    the record (impact/records.py), before any step."""
    from impact.records import RunRecordWriter

    return RunRecordWriter(out, "sph", CASE.name, CASE.hash("sph"), resume=True, t_end=T_END,
                           check_checkpoint=solver_run.check_checkpoint, snapshots=CASE["sph.snapshots"],
                           resolved_case=CASE.to_dict())


def _copy(src: Path, dst: Path) -> Path:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    return dst


# --- checkpoints ------------------------------------------------------------------------------

@st.composite
def checkpoint_mutations(draw, st0: dict, fields: dict):
    """(mutated checkpoint, whether it breaks a stated invariant): one entry of `st0` deleted,
    retyped, reshaped, given a non-finite, non-positive or out-of-range value, or changed by a
    finite factor (which a checkpoint cannot tell from a sound state)."""
    mutated = {k: np.array(v, copy=True) for k, v in st0.items()}
    key = draw(st.sampled_from(sorted(mutated)))
    a = mutated[key]
    field = fields.get(key)
    action = draw(st.sampled_from(["delete", "nonfinite", "nonpositive", "retype", "reshape", "beyond", "scale",
                                   "time"]))
    if action == "time":
        mutated["t"] = np.array(draw(st.sampled_from([-5.0, T_END + 1.0, 1e9, np.nan])))
        return mutated, True                  # t within the record's span [0, t_reached]
    if action == "delete":
        del mutated[key]
        return mutated, field is not None
    flat = a.reshape(-1)
    if action == "retype":
        mutated[key] = a.astype(np.int64) if a.dtype.kind == "f" else a.astype(np.float64) + 0.5
        return mutated, field is not None
    if action == "reshape":
        # One element more, flattened: only an entry of any length (a neighbour list) may be that.
        mutated[key] = np.append(flat, flat[:1] if flat.size else np.zeros(1, a.dtype))
        return mutated, field is not None and (len(field.shape) != 1 or field.shape[0] is not None)
    if flat.size == 0:
        return mutated, False
    i = draw(st.integers(min_value=0, max_value=flat.size - 1))
    if action == "nonfinite" and a.dtype.kind == "f":
        flat[i] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        return mutated, field is not None
    if action == "nonpositive" and a.dtype.kind == "f":
        flat[i] = draw(st.sampled_from([0.0, -1.0, -1e-300]))
        return mutated, field is not None and field.positive
    if action == "beyond" and a.dtype.kind in "iu" and field is not None and field.high is not None:
        flat[i] = field.high + draw(st.integers(min_value=0, max_value=10 ** 6))
        return mutated, True
    if action == "beyond" and a.dtype.kind in "iu" and field is not None and field.low is not None:
        flat[i] = field.low - draw(st.integers(min_value=1, max_value=10 ** 6))
        return mutated, True
    if a.dtype.kind == "f":
        flat[i] *= draw(st.sampled_from([0.5, 1.5, 3.0]))
    return mutated, False


def test_a_mutated_checkpoint_is_refused_or_resumed_never_a_traceback(records, tmp_path):
    """Silent wrong answer 7, generalised: the resume's readers (RunRecordWriter, the solver's
    check_checkpoint and State.from_checkpoint) on a checkpoint mutated in one entry."""
    from sph.run import SPHRun
    from sph.state import state_fields

    solver_run = SPHRun(CASE)
    st0 = read_checkpoint(records / "interrupted")
    fields = state_fields(solver_run.layout.n, solver_run.n_tracers, st0)
    seen = {"refused": 0, "resumed": 0}

    @FUZZ
    @given(checkpoint_mutations(st0, fields))
    def check(mutation):
        mutated, breaks = mutation
        out = _copy(records / "interrupted", tmp_path / "rec")
        with open(out / CHECKPOINT, "wb") as fh:
            np.savez(fh, **mutated)
        before = _tree(out)
        try:
            writer = _resume_writer(out, solver_run)
        except RecordError as exc:
            assert "\n" not in str(exc) and str(out) in str(exc)
            seen["refused"] += 1
        else:
            try:
                solver_run.resume(writer.checkpoint_state)
            finally:
                writer.abandon()
            assert not breaks, "a checkpoint breaking a stated invariant was accepted"
            seen["resumed"] += 1
        assert _tree(out) == before

    check()
    assert seen["refused"] and seen["resumed"]       # both outcomes drawn: the property was exercised


# --- histories --------------------------------------------------------------------------------

@st.composite
def history_mutations(draw, text: str):
    """(mutated history.csv, whether it breaks the contract): a row deleted, repeated or
    swapped with the next, the file cut inside a line, a cell made text, empty or
    non-finite, a header renamed, or a row appended."""
    lines = text.splitlines(keepends=True)
    header, rows = lines[0], lines[1:]
    action = draw(st.sampled_from(["delete", "repeat", "swap", "cut", "cell", "header", "append"]))
    i = draw(st.integers(min_value=0, max_value=len(rows) - 2))
    if action == "delete":
        return header + "".join(rows[:i] + rows[i + 1:]), True
    if action == "repeat":
        return header + "".join(rows[:i + 1] + rows[i:]), True
    if action == "swap":
        return header + "".join(rows[:i] + [rows[i + 1], rows[i]] + rows[i + 2:]), True
    if action == "cut":
        body = header + "".join(rows)
        at = draw(st.integers(min_value=len(header) + 1, max_value=len(body) - 2))
        return body[:at], True                # a line left unfinished, or whole rows lost
    columns = header.rstrip("\n").split(",")
    j = draw(st.integers(min_value=0, max_value=len(columns) - 1))
    if action == "header":
        columns[j] = draw(st.sampled_from(["", "time", columns[j] + "x", columns[(j + 1) % len(columns)]]))
        return ",".join(columns) + "\n" + "".join(rows), True
    if action == "append":
        last = rows[-1].rstrip("\n").split(",")
        last[0] = repr(float(last[0]) + 1.0)
        return header + "".join(rows) + ",".join(last) + "\n", True
    cells = rows[i].rstrip("\n").split(",")
    value = draw(st.sampled_from(["abc", "", "nan", "inf", "-inf", "1e999", "0x1p3"]))
    cells[j] = value
    undefined_ok = value in ("", "nan") and UNDEFINED_ALLOWED.fullmatch(columns[j]) is not None
    return header + "".join(rows[:i] + [",".join(cells) + "\n"] + rows[i + 1:]), not undefined_ok


@pytest.mark.parametrize("which", ["complete", "interrupted"])
def test_a_mutated_history_is_refused_by_every_reader(records, tmp_path, which):
    """Silent wrong answers 8 and 9, generalised: the comparisons' reader (load_run, which
    `check` and `report` use) on a complete record, and the resume's on an interrupted one.
    A row lost, added, repeated or out of order, a cut line or a renamed column is refused;
    an undefined value only where the contract allows one (UNDEFINED_ALLOWED)."""
    from comparisons.vv.runs import load_run
    from sph.run import SPHRun

    solver_run = SPHRun(CASE)
    text = (records / which / "history.csv").read_text()

    @FUZZ
    @given(history_mutations(text))
    def check(mutation):
        mutated, breaks = mutation
        out = _copy(records / which, tmp_path / "rec")
        (out / "history.csv").write_text(mutated)
        before = _tree(out)
        try:
            if which == "complete":
                load_run(out, "sph")
            else:
                _resume_writer(out, solver_run).abandon()
        except RecordError as exc:
            assert "\n" not in str(exc)
        else:
            assert not breaks, "a history breaking the contract was read"
        assert _tree(out) == before

    check()


# --- summaries --------------------------------------------------------------------------------

JSON_VALUES = st.one_of(st.none(), st.booleans(), st.integers(min_value=-10 ** 20, max_value=10 ** 20),
                        st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=8),
                        st.sampled_from(["nan", "inf", "jetbench-run-record/2", "sph", "fem", "complete",
                                         "interrupted"]),
                        st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=4), st.integers(),
                                                                             max_size=2))


@st.composite
def summary_mutations(draw, summary: dict):
    """(mutated summary, whether it breaks the contract): one top-level entry deleted or given
    another JSON value, or one entry of its resolved case's values."""
    mutated = copy.deepcopy(summary)
    if draw(st.integers(min_value=0, max_value=4)) == 0:
        values = mutated["resolved_case"]["values"]
        key = draw(st.sampled_from(sorted(values)))
        values[key] = draw(JSON_VALUES)
        return mutated, False         # a reader that needs the value checks it (a case is not re-validated)
    key = draw(st.sampled_from(sorted(mutated)))
    if draw(st.booleans()):
        del mutated[key]
        return mutated, key in SUMMARY_KEYS
    value = draw(JSON_VALUES)
    mutated[key] = value
    # Another format, status or method is refused by name; so is a type a reader cannot take.
    changed = value != summary[key] or type(value) is not type(summary[key])
    return mutated, changed and (key in ("format", "status", "method") or not SUMMARY_TYPES.get(key, lambda v: True)(value))


def test_a_mutated_summary_is_refused_or_read_never_a_traceback(records, tmp_path):
    """Issue 40, silent wrong answer 9 (a summary of another format was accepted), generalised:
    load_run and the record check (`python -m impact.record_check`) on a summary with one entry
    deleted or retyped; a missing required key, another format, an unknown status or method, or
    a time reached that is not a finite number is refused."""
    from comparisons.vv.runs import load_run
    from impact.record_check import check_record

    summary = json.loads((records / "complete" / "summary.json").read_text())

    @FUZZ
    @given(summary_mutations(summary))
    def check(mutation):
        mutated, breaks = mutation
        out = _copy(records / "complete", tmp_path / "rec")
        (out / "summary.json").write_text(json.dumps(mutated))
        before = _tree(out)
        problems = check_record(out)
        assert all("\n" not in p for p in problems)
        try:
            load_run(out, "sph")
        except RecordError as exc:
            assert "\n" not in str(exc)
        else:
            assert not breaks, "a summary breaking the contract was read"
        assert _tree(out) == before

    check()


# --- study tables -------------------------------------------------------------------------------

STUDY_RECORDS = ["runs/sph/a", "runs/sph/b", "runs/sph/c"]
STUDY_HEADER = "solver,status,record,row,sph.resolution,spacing_cm,t_reached_us,cpu_s,wall_s,p8.ur,message"
STUDY_ROWS = ["sph,lost,runs/sph/a,,1,,,,,,KilledWorker", "sph,lost,runs/sph/b,,2,,,,,,KilledWorker",
              "sph,not run,runs/sph/c,,3,,,,,,"]


@st.composite
def table_mutations(draw):
    """(study.csv text, whether it breaks the table's contract): a row deleted or repeated, a
    record path moved outside the study or renamed, a required header renamed, a number cell
    made text, or a free cell (the message) changed."""
    rows = list(STUDY_ROWS)
    header = STUDY_HEADER.split(",")
    action = draw(st.sampled_from(["delete", "repeat", "outside", "rename", "header", "number", "message"]))
    i = draw(st.integers(min_value=0, max_value=len(rows) - 1))
    cells = rows[i].split(",")
    breaks = True
    if action == "delete":
        del rows[i]
    elif action == "repeat":
        rows.insert(i, rows[i])
    elif action == "outside":
        cells[2] = draw(st.sampled_from(["../../OTHER", "/etc", "runs/../../x", "runs/sph/../../../y"]))
        rows[i] = ",".join(cells)
    elif action == "rename":
        cells[2] = draw(st.sampled_from(["runs/sph/z", "runs/fem/a", ""]))
        rows[i] = ",".join(cells)
    elif action == "header":
        j = draw(st.sampled_from([0, 1, 2, 5, 9]))           # solver, status, record, spacing_cm, the metric
        header[j] = draw(st.sampled_from(["", header[j] + "_", "x"]))
    elif action == "number":
        j = draw(st.sampled_from([5, 6, 7, 8, 9]))
        cells[j] = draw(st.sampled_from(["abc", "0.04cm", "--", "1,2"]))     # "1,2": a cell too many
        rows[i] = ",".join(cells)
    else:
        cells[10] = draw(st.text(alphabet="abc xyz", max_size=12))
        rows[i] = ",".join(cells)
        breaks = False
    return ",".join(header) + "\n" + "\n".join(rows) + "\n", breaks


@FUZZ
@given(table_mutations())
def test_a_mutated_study_table_is_refused_by_its_readers(tmp_path_factory, mutation):
    """Silent wrong answers 10 and traceback 11, generalised: the study section's reader
    (comparisons/report/study_section.py: load) and the section itself on a table changed in one row
    or cell: a row lost or added, a record outside the study or not its own, a renamed column
    or a number column holding text is a ValueError naming study.csv; the section never
    raises another exception."""
    from comparisons.report.study_section import load

    text, breaks = mutation
    study = tmp_path_factory.mktemp("study")
    (study / "study.json").write_text(json.dumps({"name": "s", "solvers": ["sph"], "metrics": ["p8.ur"],
                                                  "factors": {"sph.resolution": [1, 2, 3]}, "one_at_a_time": {},
                                                  "records": STUDY_RECORDS}))
    (study / "study.csv").write_text(text)
    try:
        load(study)
    except ValueError as exc:
        assert "study.csv" in str(exc) and "\n" not in str(exc)
        return
    assert not breaks, "a table breaking its contract was read"


# The section draws its figures (about 1.3 s an example): the tables the reader takes are the free
# message cell's (table_mutations' one action that keeps the contract), twenty of them.
@settings(max_examples=20, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.integers(min_value=0, max_value=len(STUDY_ROWS) - 1), st.text(alphabet="abc xyz,\"'|*#<>", max_size=12))
def test_a_study_table_the_reader_takes_the_section_takes_too(tmp_path_factory, row, message):
    """The study section (comparisons/report/study_section.py: section) on a table whose message
    cell holds any text (commas, quotes and markdown's characters included, quoted as a CSV
    writer quotes them) renders without an exception."""
    import csv
    import io

    from comparisons.vv.checks import load_tolerances
    from comparisons.report.study_section import load, section

    rows = [r.split(",") for r in STUDY_ROWS]
    rows[row][10] = message
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(STUDY_HEADER.split(","))
    writer.writerows(rows)
    study = tmp_path_factory.mktemp("study")
    (study / "study.json").write_text(json.dumps({"name": "s", "solvers": ["sph"], "metrics": ["p8.ur"],
                                                  "factors": {"sph.resolution": [1, 2, 3]}, "one_at_a_time": {},
                                                  "records": STUDY_RECORDS}))
    (study / "study.csv").write_text(buffer.getvalue())
    load(study)
    section(study, load_tolerances()["convergence"], study / "figures")


# --- tasks.json -------------------------------------------------------------------------------

TASK = {"returncode": 0, "stderr": "", "wall_s": 12.5, "cpu_s": 20.0, "peak_rss_mb": 300.0, "host": "h",
        "threads": 1, "threads_most": 2, "source": "abc", "status": "complete", "t_reached": 0.5,
        "outcome": "recorded", "sittings": 1, "worker_deaths": 0}


@st.composite
def tasks_mutations(draw, key: str):
    """(tasks.json text, whether it breaks the task list's contract): one field of a task entry
    deleted or retyped, the entry made another JSON value, or the file cut."""
    tasks = {key: dict(TASK), "sph/other": dict(TASK)}
    action = draw(st.sampled_from(["delete", "retype", "retype", "entry", "cut"]))
    field = draw(st.sampled_from(sorted(TASK)))
    if action == "cut":
        text = json.dumps(tasks)
        return text[:draw(st.integers(min_value=0, max_value=len(text) - 1))], True
    if action == "entry":
        tasks[key] = draw(JSON_VALUES)
        return json.dumps(tasks), not isinstance(tasks[key], dict)
    if action == "delete":
        del tasks[key][field]
        return json.dumps(tasks), False       # every field may be absent (a lost task has two)
    value = draw(JSON_VALUES)
    tasks[key][field] = value
    return json.dumps(tasks), not TASK_FIELDS[field](value)


SMOKE = Path(__file__).resolve().parents[1] / "studies" / "smoke.toml"


def test_a_mutated_task_list_is_refused_or_read_never_a_traceback(tmp_path):
    """Traceback 11, generalised: tasks.json with one field of a task mutated. read_tasks
    refuses it (StudyError naming the file) or every reader of the entries takes it: the
    scheduling estimate (_measured, expected_cpu_s), the sittings' sum, the table's rows and
    the summary lines of `studies run`."""
    from studies.execute import StudyError, _measured, expected_cpu_s, read_tasks, with_earlier_sittings
    from studies.spec import load_study
    from studies.table import rows

    study = load_study(SMOKE)
    spec = study.runs()[0]
    key = f"{spec.solver}/{spec.run_id}"
    case = load_case(PAPER, {"sph.t_end": T_END})
    out = tmp_path / "out"
    out.mkdir()

    @FUZZ
    @given(tasks_mutations(key))
    def check(mutation):
        text, breaks = mutation
        (out / "tasks.json").write_text(text)
        try:
            tasks = read_tasks(out / "tasks.json")
        except StudyError as exc:
            assert "tasks.json" in str(exc) and "\n" not in str(exc)
        else:
            assert not breaks, "a task list breaking its contract was read"
            expected_cpu_s(case, spec.solver, _measured(out, spec, tasks))
            with_earlier_sittings({"cpu_s": 1.0, "wall_s": 1.0}, tasks.get(key))
            rows(study, out, tasks)
            [t.get("worker_deaths", 0) > 0 for t in tasks.values()]
        assert (out / "tasks.json").read_text() == text

    check()

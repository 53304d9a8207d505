"""Every way a case file can be wrong is a case error (design §10): exit 2, one line naming the
file, no traceback and no record. The fixed examples are the inputs a new user tries first;
the property test mutates cases/paper.toml at random, as a fuzzer would."""
from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
import tomllib

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from impact.case import CaseError, case_from_dict, load_case
from impact.host import estimated_size

from .conftest import PAPER, ROOT

PAPER_DICT = tomllib.loads(PAPER.read_text())


def _run(case_path, out, *extra, timeout=120):
    return subprocess.run([sys.executable, "-m", "sph", "run", str(case_path), "--out", str(out), "--quiet",
                           "--t-end", "0.002", *extra], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _write(tmp_path, text: str | bytes, name="case.toml"):
    path = tmp_path / name
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    return path


PAPER_TEXT = PAPER.read_text()
BAD_FILES = {
    "not UTF-8": (bytes(range(128, 256)) * 2 + b"\xff" * 44, "is not UTF-8 text"),   # 300 bytes
    "empty": ("", "is empty"),
    "only a comment": ("# nothing here\n", "is empty"),
    "a key given twice": (PAPER_TEXT.replace("[geometry]\n", "[geometry]\nradius = \"1 cm\"\n", 1), "not valid TOML"),
    "a table where a number belongs": (PAPER_TEXT.replace('radius = "0.24 cm"', "radius = { value = 0.24 }"),
                                       "geometry.radius"),
    "a list where a string belongs": (PAPER_TEXT.replace('name = "paper"', 'name = ["paper"]'), "key 'name'"),
    "a boolean for a length": (PAPER_TEXT.replace('radius = "0.24 cm"', "radius = true"), "key 'geometry.radius'"),
}


@pytest.mark.parametrize("what", list(BAD_FILES))
def test_a_case_file_that_cannot_be_read_as_a_case_is_a_case_error(tmp_path, what):
    """Exit 2 with one line that names the file (or the key) and what is allowed; no record."""
    text, words = BAD_FILES[what]
    assert text != PAPER_TEXT, "the example no longer changes cases/paper.toml"
    path = _write(tmp_path, text)
    res = _run(path, tmp_path / "out")
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1 and words in res.stderr, res.stderr
    assert not (tmp_path / "out").exists()


def test_a_directory_or_a_missing_file_as_the_case_is_a_case_error(tmp_path):
    for path, words in ((tmp_path, "is a directory"), (tmp_path / "nowhere.toml", "does not exist")):
        res = _run(path, tmp_path / "out")
        assert res.returncode == 2 and words in res.stderr and "Traceback" not in res.stderr, res.stderr
        assert str(path) in res.stderr and not (tmp_path / "out").exists()


@pytest.mark.parametrize("setting, words", [
    ("geometry.radius=true", "geometry.radius"),
    ("geometry.radius={a = 1}", "geometry.radius"),
    ("sph.kernel=[1, 2]", "sph.kernel"),
    ("sph.snapshots=[{a = 1}]", "sph.snapshots"),
    ("sph.snapshots=[inf]", "sph.snapshots"),
    ("sph.courant=\"0.3 furlong\"", "sph.courant"),
    ("impact.velocity=\"100 m/s/s\"", "impact.velocity")])
def test_a_set_value_of_the_wrong_type_is_a_case_error(tmp_path, setting, words):
    """The same rule for `--set` values, which are read as TOML."""
    res = _run(PAPER, tmp_path / "out", "--set", setting)
    assert res.returncode == 2 and words in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert not (tmp_path / "out").exists()


# --- the property test ----------------------------------------------------------------------

def toml_value(v) -> str:
    """A TOML literal (JSON string escapes are TOML's; a lone surrogate makes invalid TOML,
    which is itself a case the loader must refuse cleanly)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == math.inf else ("-inf" if v == -math.inf else repr(v)))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(case: dict) -> str:
    """The case dict as a TOML file: top-level values, then each table as inline tables, the
    probes as an array of tables."""
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in case.items() if k != "probes"]
    for probe in case.get("probes", []):
        lines.append("[[probes]]")
        lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in probe.items()]
    return "\n".join(lines) + "\n"


def _paths(table, prefix=()):
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _paths(value, prefix + (key,))
        else:
            yield prefix + (key,)


PATHS = sorted(_paths({k: v for k, v in PAPER_DICT.items() if k != "probes"}))
VALUES = st.one_of(
    st.integers(min_value=-10**30, max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, 1e-308, -1.0, 0.0, 5e-324, -math.inf]),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(["0.24 cm", "1e400 cm", "-3 m/s", "12 parsec", "5 furlong/fortnight", "1 cm cm", "µs",
                     "2 Mbar", "nan cm", "inf us", "0x10", "½ cm", "1 m**-3", "()", "[1]", "1 /", "é"]),
    st.lists(st.integers(min_value=-5, max_value=100), max_size=3),
    st.dictionaries(st.sampled_from(["a", "value", "radius"]), st.integers(), max_size=2),
)


@st.composite
def mutated_cases(draw):
    """The paper case with a few keys deleted, retyped or given odd values, a few unknown keys
    or nested tables added, and sometimes its probes damaged."""
    case = copy.deepcopy(PAPER_DICT)
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        path = draw(st.sampled_from(PATHS))
        table = case
        for part in path[:-1]:
            table = table.setdefault(part, {}) if isinstance(table.get(part, {}), dict) else {}
        action = draw(st.sampled_from(["delete", "replace", "replace", "nest", "unknown"]))
        if action == "delete":
            table.pop(path[-1], None)
        elif action == "replace":
            table[path[-1]] = draw(VALUES)
        elif action == "nest":
            table[path[-1]] = {"inner": draw(VALUES)}
        else:
            table[draw(st.text(min_size=1, max_size=8))] = draw(VALUES)
    if draw(st.booleans()) and case.get("probes"):
        probe = case["probes"][0]
        probe[draw(st.sampled_from(["r", "z", "name", "layer"]))] = draw(VALUES)
    return case


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_cases())
def test_the_case_loader_raises_only_case_errors(raw):
    """Whatever the mutation, loading either gives a case or raises CaseError: never another
    exception (a traceback for the user)."""
    try:
        case_from_dict(raw, where="mutated.toml")
    except CaseError as exc:
        assert str(exc).strip() and "\n" not in str(exc).strip()


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(PATHS), VALUES)
def test_a_set_override_raises_only_case_errors(path, value):
    """`--set KEY=VALUE` with any value (written as TOML would read it back)."""
    try:
        load_case(PAPER, {".".join(path): value})
    except CaseError:
        pass


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.filter_too_much])
@given(mutated_cases())
@pytest.mark.integration
def test_the_command_exits_0_or_2_and_writes_a_record_only_for_a_run(tmp_path_factory, raw):
    """The command on a mutated case file: exit 0 (a complete record), 2 (a one-line case
    error, no record) or 1 (a valid case that blows up, such as a huge E0: a record whose status is
    `failed` with the diagnosis in its message, the standards' "a blow-up stops with a diagnosis"),
    never a traceback. 12 examples: each is a solver process (about 2 s)."""
    tmp = tmp_path_factory.mktemp("mutated")
    path = tmp / "case.toml"
    path.write_text(toml_text(raw), encoding="utf-8", errors="surrogatepass")
    # A valid case of many more particles (a larger radius, a finer resolution) is the
    # ordinary path, tested elsewhere; here it would only cost CI minutes in its layout.
    try:
        valid = load_case(path, {"sph.t_end": 0.002})
    except CaseError:
        valid = None
    assume(valid is None or estimated_size(valid, "sph") <= 20_000)
    res = _run(path, tmp / "out", timeout=300)
    assert "Traceback" not in res.stderr, res.stderr
    assert res.returncode in (0, 1, 2), res.stderr
    if res.returncode == 2:
        assert not (tmp / "out").exists()
    else:
        from impact.reading import read_summary
        summary = read_summary(tmp / "out")
        if res.returncode == 0:
            assert summary["status"] == "complete"
        else:
            assert summary["status"] == "failed" and summary["message"] and summary["message"] in res.stderr

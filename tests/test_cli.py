"""The `jetbench` command line (jetbench/cli.py) and the package as installed: help and
usage lines, the parameter table, the command quoted back to the user, bundled cases and
studies from any directory, the wheel's layout and the records' provenance."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from impact.case import REQUIRED, load_case, parameters
from impact.provenance import RECORDED_LIBRARIES, library_versions
from impact.reading import read_snapshots, read_summary
from impact.schedule import snapshot_times

from .conftest import PAPER, ROOT, signal_at_step

BIN = Path(sys.executable).parent


def _jetbench(*args, cwd=ROOT, env=None, timeout=300):
    # The installed console script (make venv installs the package into the venv).
    script = BIN / "jetbench"
    assert script.is_file(), f"{script}: the package is not installed in this environment (make venv)"
    return subprocess.run([str(script), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env)


def _in_process(capsys, *args):
    """jetbench's main in this process: (exit code, stdout, stderr); argparse's help and
    usage errors end in SystemExit, as they do at the terminal."""
    from jetbench.cli import main

    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_version_and_help_go_to_stdout_with_exit_0_and_name_the_program(capsys):
    # Through the installed console script once: the version from the package's metadata.
    res = _jetbench("--version")
    assert res.returncode == 0 and res.stderr == ""
    assert res.stdout.startswith("jetbench 0.1.0") and "numpy " in res.stdout and "scikit-fem " in res.stdout
    for args, usage in ((("--help",), "usage: jetbench "), (("run", "--help"), "usage: jetbench run "),
                        (("run", "sph", "--help"), "usage: jetbench run sph "),
                        (("run", "fem", "--help"), "usage: jetbench run fem "),
                        (("report", "--help"), "usage: jetbench report "), (("check", "--help"), "usage: jetbench check "),
                        (("study", "--help"), "usage: jetbench study "), (("keys", "--help"), "usage: jetbench keys "),
                        (("convergence", "--help"), "usage: jetbench convergence ")):
        code, out, err = _in_process(capsys, *args)
        assert code == 0 and out.startswith(usage) and err == "", (args, err)
    # Every option of the solver and study commands is reachable through jetbench.
    sph_help = _in_process(capsys, "run", "sph", "--help")[1]
    for option in ("--out", "--t-end", "--resolution", "--set", "--resume", "--overwrite", "--checkpoint-every"):
        assert option in sph_help
    assert "--refine" in _in_process(capsys, "run", "fem", "--help")[1]
    study_help = _in_process(capsys, "study", "--help")[1]
    for option in ("--scheduler", "--workers", "--tls-ca-file", "--tls-cert", "--tls-key", "--security"):
        assert option in study_help
    # The module forms stay, each with its own name.
    res = subprocess.run([sys.executable, "-m", "sph", "run", "--help"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0 and res.stdout.startswith("usage: python -m sph run ")
    # A usage error: exit 2, on stderr, naming the program.
    code, out, err = _in_process(capsys, "frobnicate")
    assert code == 2 and out == "" and err.startswith("usage: jetbench ")


def test_keys_lists_every_case_key_from_the_one_parameter_table(capsys):
    code, stdout, _ = _in_process(capsys, "keys")
    assert code == 0
    rows = {line.split()[0]: line for line in stdout.splitlines()[1:]}
    table = parameters()
    assert set(rows) == set(table)               # every key, no other
    assert rows["sph.h_factor"].split()[1:3] == ["1.3", "1"]          # default, unit (dimensionless)
    assert rows["geometry.radius"].split()[1:3] == ["required", "cm"]
    assert "(one of: quadratic, cubic_spline, wendland_c2)" in rows["sph.kernel"]
    fem = _in_process(capsys, "keys", "fem")[1].splitlines()[1:]
    assert {line.split()[0] for line in fem} == {k for k in table if k.startswith("fem.")}
    assert sum(p.default is REQUIRED for p in table.values()) == stdout.count(" required ")


def test_a_reader_that_stops_early_ends_the_command_quietly():
    """`jetbench keys | head`: the reader is gone before the table is written (closed at once,
    while the command still imports); no traceback, and the exit status 128 + SIGPIPE that a
    shell's own commands give."""
    script = BIN / "jetbench"
    proc = subprocess.Popen([str(script), "keys"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 128 + signal.SIGPIPE and "Traceback" not in err, err


def test_the_resume_hint_quotes_the_command_the_user_typed(tmp_path, monkeypatch, capsys):
    """SIGTERM during `jetbench run sph`: the hint to go on is a `jetbench run sph` line with
    the user's own case, --out and every other option (issue 40, 6: the hint dropped them);
    the record itself names no command."""
    from jetbench.cli import main

    signal_at_step(monkeypatch, 10, signal.SIGTERM)
    out = tmp_path / "my run"
    code = main(["run", "sph", "paper", "--out", str(out), "--t-end", "0.5", "--quiet"])
    assert code == 128 + signal.SIGTERM
    err = capsys.readouterr().err
    assert f"continue with: jetbench run sph paper --out '{out}' --t-end 0.5 --quiet --resume" in err
    assert "python -m" not in read_summary(out)["message"]


def test_a_run_writes_its_final_state_whatever_the_case_snapshot_times(paper_run_res1, fem_paper_run):
    """The paper case lists frames at 0, 9, 30, 50 and 85 µs; the CI runs end at 10.95 µs, and
    keep 0, 9 and their end (the record contract: the state a run ends with is in it)."""
    assert snapshot_times([0.0, 9.0, 30.0], 2.0) == [0.0, 2.0]
    assert snapshot_times([0.0, 2.0], 2.0 + 1e-12) == [0.0, 2.0 + 1e-12]      # the end is not taken twice
    for out in (paper_run_res1[1], fem_paper_run[1]):
        s = read_summary(out)
        assert s["snapshot_times"] == [0.0, 9.0, s["t_reached"]] and s["t_reached"] == pytest.approx(10.95)
        assert [t for t, _ in read_snapshots(out)] == s["snapshot_times"]


def test_a_fem_run_that_ends_at_its_first_inverted_element_keeps_that_state(tmp_path):
    """The Lagrangian FEM's normal end, the first inverted element (about 20 µs on the coarse
    mesh), is a snapshot of the record too."""
    from reference_fem.run import run

    out = tmp_path / "fem"
    s = run(load_case(PAPER, {"fem.t_end": 40.0, "fem.element_size": 0.04, "fem.snapshots": [0.0, 5.0]}), out,
            quiet=True)
    assert s["status"] == "element_inverted" and s["t_reached"] < 40.0
    assert [t for t, _ in read_snapshots(out)] == [0.0, 5.0, s["t_reached"]]


def test_a_record_keeps_the_versions_of_python_and_its_numerical_libraries(paper_run_res1):
    s = read_summary(paper_run_res1[1])
    assert s["versions"] == library_versions()
    assert set(s["versions"]) == {"python", *RECORDED_LIBRARIES} and "absent" not in s["versions"].values()
    assert s["code_version"].startswith("0.1.0+g")          # this checkout: the version and the commit


def _copy_packages(dest: Path):
    import shutil

    for package in ("impact", "sph", "reference_fem", "comparisons", "studies", "jetbench"):
        shutil.copytree(ROOT / package, dest / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "cases", dest / "jetbench" / "cases")


def test_the_code_version_names_a_commit_only_inside_the_package_s_own_checkout(tmp_path):
    """The packages inside another project's git repository (a venv in a user's repository,
    or a copy at its top) record the package version alone, never that repository's commit."""
    probe = "from impact.records import code_version; print(code_version())"
    for name, below in (("venv_inside", "lib/site-packages"), ("at_the_top", ".")):
        other = tmp_path / name
        root = other / below
        _copy_packages(root)
        (other / "pyproject.toml").write_text('[project]\nname = "someone-else"\n')
        for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                    ["git", "-c", "user.name=u", "-c", "user.email=u@x", "commit", "-qm", "theirs"]):
            subprocess.run(cmd, cwd=other, check=True, capture_output=True)
        res = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True,
                             env=dict(os.environ, PYTHONPATH=str(root.resolve())))
        assert res.returncode == 0, res.stderr
        assert res.stdout.strip() == "0.1.0", (name, res.stdout)   # the metadata's version, no "+g<their commit>"


@pytest.mark.integration
def test_the_wheel_ships_the_bundled_cases_and_studies_and_runs_them_by_name(tmp_path):
    """Built as pip builds it and unpacked outside the checkout, the wheel finds its bundled
    case and studies by name, and its version carries no commit."""
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(ROOT)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    (wheel,) = wheels.glob("jetbench-*.whl")
    res = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    env = dict(os.environ, PYTHONPATH=str(site))
    away = tmp_path / "elsewhere"
    away.mkdir()
    res = _jetbench("--version", cwd=away, env=env)
    assert res.returncode == 0 and res.stdout.startswith("jetbench 0.1.0 ("), res.stdout
    listing = _jetbench("studies", cwd=away, env=env).stdout
    rows = [line.split() for line in listing.splitlines()]
    assert ["paper", str(site / "studies" / "paper.toml")] in rows and any(r[:1] == ["smoke"] for r in rows)
    cases = _jetbench("cases", cwd=away, env=env).stdout
    assert str(site / "jetbench" / "cases" / "paper.toml") in cases
    probe = ("from studies.spec import load_study, resolve_study; s = load_study(resolve_study('paper')); "
             "print(s.base)")
    res = subprocess.run([sys.executable, "-c", probe], cwd=away, capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == str(site / "jetbench" / "cases" / "paper.toml")


@pytest.mark.integration
def test_a_bundled_study_runs_from_an_empty_directory_through_the_installed_command(tmp_path):
    """`jetbench study smoke --out s` in an empty directory outside the checkout: both solvers
    run on the bundled paper case, and the table lists them complete."""
    res = _jetbench("study", "smoke", "--out", "s", "--workers", "2", "--quiet", cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    import pandas as pd

    table = pd.read_csv(tmp_path / "s" / "study.csv")
    assert sorted(table["solver"]) == ["fem", "sph"] and set(table["status"]) == {"complete"}
    # The bundled case, with the study's levels (studies/smoke.toml) set.
    levels = {"sph": {"sph.t_end": 0.5, "sph.resolution": 1}, "fem": {"fem.t_end": 0.5, "fem.element_size": 0.02}}
    for record in table["record"]:
        s = read_summary(tmp_path / "s" / record)
        assert s["case_hash"] == load_case(PAPER, levels[s["method"]]).hash(s["method"])


def test_the_compile_step_runs_valid_cases_of_both_geometries_and_both_fem_modes():
    """`jetbench compile` (make venv) warms the Numba cache with WARM_RUNS: each must be a
    valid short case of the bundled paper case (the options as the solvers' commands read
    them), and together they reach the 3D and r–z SPH and the Lagrangian and ALE FEM."""
    from impact.case import bundled_cases, load_case, parse_override
    from jetbench.compile import WARM_RUNS

    reached = set()
    for solver, options in WARM_RUNS:
        opts = dict(zip(options[::2], options[1::2]))
        sets = dict(parse_override(v) for k, v in zip(options[::2], options[1::2]) if k == "--set")
        case = load_case(bundled_cases()["paper"], dict(sets, **{f"{solver}.t_end": float(opts["--t-end"])}))
        assert case[f"{solver}.t_end"] <= 0.1          # short: the compile step is not a run
        reached.add((solver, case["sph.geometry"] if solver == "sph" else case["fem.mode"]))
    assert reached == {("sph", "3d"), ("sph", "axisymmetric"), ("fem", "lagrangian"), ("fem", "ale")}


def test_the_first_compilation_is_announced_once_and_timed_apart_from_the_loop(capsys):
    """Issue 41, 3: a cold first run was silent for about 45 s, and its rate included the
    compile (2.64e3 particle-steps/s against 4.5e4 warm). CompileWatch prints one line before
    the first compilation, none for a function already compiled, and times every compile, so
    the driver takes it out of the loop's seconds (impact/driver.py)."""
    import time

    import numba

    from impact.compiling import CompileWatch

    @numba.njit(cache=False)
    def twice(x):
        return 2.0 * x

    @numba.njit(cache=False)
    def thrice(x):
        return 3.0 * x

    with CompileWatch("SPH") as watch:
        start = time.perf_counter()
        twice(1.0)
        thrice(1.0)
        twice(2.0)                      # compiled already: neither printed nor timed again
        end = time.perf_counter()
    err = capsys.readouterr().err
    assert err.count("compiling the SPH kernels (first run only; `jetbench compile` does it ahead)") == 1
    assert len(watch.intervals) == 2                           # one per compilation
    # Every compile lies inside the calls, and takes time (an njit compile is tens of ms).
    assert 0.0 < watch.seconds() <= end - start
    assert watch.seconds(end, end + 10.0) == 0.0
    twice(3.0)
    assert capsys.readouterr().err == ""                      # no listener once the run is over


@pytest.mark.integration
def test_the_core_install_runs_both_solvers_check_and_report_without_the_extras(paper_run_res1, fem_paper_run,
                                                                                tmp_path):
    """Issue 41, 6: pyvista/VTK (the 3D Fig. 6) and Dask/bokeh (studies) are extras
    (pyproject.toml [render], [study]). With them made unimportable (stub packages first on
    the path, for this process and every child), the solvers run, `check` judges and `report`
    writes its page with matplotlib figures and says so; `study` is exit 2 naming the extra.
    The extras are hidden as an absent package is: sys.modules[name] = None makes `import`
    raise ImportError and importlib.util.find_spec return None (what pint probes)."""
    stubs = tmp_path / "stubs"
    stubs.mkdir()
    (stubs / "sitecustomize.py").write_text(
        "import sys\nfor name in ('pyvista', 'vtk', 'vtkmodules', 'dask', 'distributed', 'bokeh'):\n"
        "    sys.modules[name] = None\n")
    env = dict(os.environ, PYTHONPATH=f"{stubs}{os.pathsep}{ROOT}")
    probe = subprocess.run([sys.executable, "-c", "import pyvista"], env=env, capture_output=True, text=True)
    assert probe.returncode == 1 and "ModuleNotFoundError" in probe.stderr        # hidden in every child

    def run(*args):
        return subprocess.run([sys.executable, *args], cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600)

    for solver in ("sph", "reference_fem"):
        res = run("-m", solver, "run", str(PAPER), "--out", f"{solver}-run", "--t-end", "0.3", "--quiet")
        assert res.returncode == 0, res.stderr
    res = run("-m", "comparisons", "check", "--case", str(PAPER), "--sph", str(paper_run_res1[1]),
              "--fem", str(fem_paper_run[1]))
    assert res.returncode in (0, 1) and "Traceback" not in res.stderr and "gates: " in res.stdout, res.stderr
    res = run("-m", "comparisons", "report", "--case", str(PAPER), "--sph", str(paper_run_res1[1]),
              "--fem", str(fem_paper_run[1]), "--out", "report")
    assert res.returncode == 0, res.stderr
    text = (tmp_path / "report" / "report.md").read_text()
    assert "(matplotlib)" in text and (tmp_path / "report" / "fig6_deformation.png").is_file()
    res = run("-m", "studies", "run", "smoke", "--out", "study", "--quiet")
    assert res.returncode == 2 and "pip install 'jetbench[study]'" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "study").exists()


def test_every_analysis_has_one_entry_point_under_jetbench(capsys):
    """Issue 42, 4: the analyses of particular questions are reached as `jetbench analyse NAME`
    (comparisons.ANALYSES), each one's own options behind it; an unknown name is a usage
    error (exit 2) naming the allowed ones."""
    from comparisons import ANALYSES

    for name in ANALYSES:
        code, out, err = _in_process(capsys, "analyse", name, "--help")
        assert code == 0 and out.startswith(f"usage: jetbench analyse {name}"), (name, out[:80], err)
    code, out, err = _in_process(capsys, "analyse", "nothing")
    assert code == 2 and "invalid choice: 'nothing'" in err and "open-question" in err

"""Shared fixtures: short SPH runs made once per test session (they are the expensive part)."""
from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from impact.case import load_case

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "cases" / "paper.toml"

# The fixtures that run a whole solver (seconds to tens of seconds each). A test that uses one
# is an integration test whatever its file says: `make test` runs it, `make test-fast` (the
# edit loop, under a minute on 2 cores) does not (pytest_collection_modifyitems below).
WHOLE_RUN_FIXTURES = frozenset({"paper_run_res1", "family_run_res1", "family_run_res2", "fem_paper_run",
                                "fem_coarse_run", "rz_paper_runs", "control_runs", "fem_fine_run", "records",
                                "short_record", "other_run"})


def pytest_collection_modifyitems(config, items):
    for item in items:
        if WHOLE_RUN_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.integration)


@pytest.fixture(scope="session")
def paper_case():
    return load_case(PAPER)


def made_once(tmp_path_factory, name, make):
    """The directory `make(directory)` fills, made once per test session even when
    `make test` spreads the tests over several processes (pytest-xdist): the first worker to
    ask makes it, under a lock in the directory its workers share, and the others wait and
    read it. A session fixture's records are read-only to its tests, so sharing them between
    workers is sharing them between tests, as one process does."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        directory = tmp_path_factory.mktemp(name)
        make(directory)
        return directory
    common = tmp_path_factory.getbasetemp().parent     # this session's, above each worker's own
    directory = common / f"shared-{name}"
    with open(common / f"shared-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (directory / ".made").exists():
            shutil.rmtree(directory, ignore_errors=True)     # a worker that failed midway
            directory.mkdir()
            make(directory)
            (directory / ".made").touch()
    return directory


def _sph_run(tmp_path_factory, name, **overrides):
    from impact.reading import read_summary
    from sph.run import run

    case = load_case(PAPER, overrides)
    out = made_once(tmp_path_factory, name, lambda d: run(case, d / "run", quiet=True)) / "run"
    return case, out, read_summary(out)


# The comparison window of the paper's Figs. 4 and 5 (and of comparisons/tolerances.toml).
T_COMPARE = 10.95


@pytest.fixture(scope="session")
def paper_run_res1(tmp_path_factory):
    """The paper case at resolution 1 over the comparison window."""
    return _sph_run(tmp_path_factory, "paper_res1", **{"sph.t_end": T_COMPARE})


# The CI's convergence levels: resolutions 1 and 2 of the lattice family, the study's SPH
# levels that `make check` judges (design §4, "Layouts and resolution": the paper layout is its own point, not a level).
FAMILY = {"sph.layout": "lattice", "sph.t_end": T_COMPARE, "sph.snapshots": [0.0]}


@pytest.fixture(scope="session")
def family_run_res1(tmp_path_factory):
    """The lattice family's first level (1377 particles) over the comparison window."""
    return _sph_run(tmp_path_factory, "family_res1", **FAMILY, **{"sph.resolution": 1})


@pytest.fixture(scope="session")
def family_run_res2(tmp_path_factory):
    """Its second level (11866 particles): the finest SPH the CI gates afford."""
    return _sph_run(tmp_path_factory, "family_res2", **FAMILY, **{"sph.resolution": 2})


def _fem_run(tmp_path_factory, name, **overrides):
    from reference_fem.run import run

    case = load_case(PAPER, dict({"fem.t_end": T_COMPARE}, **overrides))
    out = made_once(tmp_path_factory, name, lambda d: run(case, d / "run", quiet=True)) / "run"
    return case, out


@pytest.fixture(scope="session")
def fem_paper_run(tmp_path_factory):
    """The FEM on the paper mesh (0.01 cm) over the comparison window."""
    return _fem_run(tmp_path_factory, "fem_paper")


@pytest.fixture(scope="session")
def fem_coarse_run(tmp_path_factory):
    """The FEM on the 0.02 cm mesh: the second level of the CI's convergence study."""
    return _fem_run(tmp_path_factory, "fem_coarse", **{"fem.element_size": 0.02})


def signal_at_step(monkeypatch, step_to_signal, signum):
    """Send a real signal to this process when the driver's loop (impact/driver.py) reports
    `step_to_signal` (it is served at the top of that step, as a terminal's would be)."""
    import impact.driver as driver

    original = driver.advance

    def advance(bar, t, step, dt):
        if step == step_to_signal:
            os.kill(os.getpid(), signum)
        original(bar, t, step, dt)

    monkeypatch.setattr(driver, "advance", advance)


def scale_time_step(monkeypatch, solver: str, factor: float):
    """Multiply a solver's stable time step by `factor` (a step too long to be stable), to
    force the blow-ups the diagnosis tests need: the production code has no such option."""
    if solver == "sph":
        import sph.particle_run as module      # where both SPH steps take their Δt
        name = "cfl_time_step"
    else:
        import reference_fem.run as module
        name = "stable_time_step"
    original = getattr(module, name)
    monkeypatch.setattr(module, name, lambda *args: factor * original(*args))


def start_from_nodes(monkeypatch, x):
    """Start the FEM from the nodes `x` of the case's own grid instead of the mesh's (a
    distorted or inverted element at t = 0), with the element masses of their volumes."""
    import reference_fem.run as module
    from reference_fem.state import state_from_nodes

    monkeypatch.setattr(module, "initial_state",
                        lambda case, mesh, rho0: state_from_nodes(case, mesh, np.array(x, dtype=float), rho0))

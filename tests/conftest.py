"""Shared fixtures: short SPH runs made once per test session (they are the expensive part)."""
from __future__ import annotations

from pathlib import Path

import pytest

from impact.case import load_case

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "cases" / "paper.toml"


@pytest.fixture(scope="session")
def paper_case():
    return load_case(PAPER)


def _sph_run(tmp_path_factory, name, **overrides):
    from sph.run import run

    case = load_case(PAPER, overrides)
    out = tmp_path_factory.mktemp(name) / "run"
    summary = run(case, out, quiet=True)
    return case, out, summary


@pytest.fixture(scope="session")
def paper_run_res1(tmp_path_factory):
    """The paper case at resolution 1 to 10 µs (the issue's verification run)."""
    return _sph_run(tmp_path_factory, "paper_res1", **{"sph.t_end": 10.0})


@pytest.fixture(scope="session")
def paper_run_res2(tmp_path_factory):
    """Resolution 2 to 2 µs: long enough for the plateau and arrivals at layers 8 and 12."""
    return _sph_run(tmp_path_factory, "paper_res2", **{"sph.t_end": 2.0, "sph.resolution": 2})

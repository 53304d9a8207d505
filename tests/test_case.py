"""Case loading: units and the errors of design §10 (key, value, what is allowed; exit 2)."""
import subprocess
import sys
import tomllib

import pytest

from impact.case import CaseError, case_from_dict, load_case

from .conftest import PAPER, ROOT


def paper_dict():
    return tomllib.loads(PAPER.read_text())


def test_paper_case_in_internal_units(paper_case):
    c = paper_case
    # design §1 conversions: 100 m/s = 0.01 cm/µs, 1.18 mPa·s = 1.18e-8 g/(cm·µs).
    assert c.velocity == pytest.approx(0.01, rel=1e-12)
    assert c["material.viscosity"] == pytest.approx(1.18e-8, rel=1e-12)
    assert c.radius == pytest.approx(0.24) and c.height == pytest.approx(0.75)
    assert c["sph.snapshots"] == (0.0, 9.0, 30.0, 50.0, 85.0)
    # design §7 anchors, computed from the case: Us = 0.55199 cm/µs, ρ0·Us·u = 0.013800 Mbar.
    assert c.shock_speed() == pytest.approx(0.55199, abs=5e-6)
    assert c.water_hammer_pressure() == pytest.approx(0.013800, abs=5e-7)


def _error(mutate, match):
    raw = paper_dict()
    mutate(raw)
    with pytest.raises(CaseError, match=match):
        case_from_dict(raw)


def test_negative_radius():
    _error(lambda d: d["geometry"].update(radius="-0.24 cm"), r"geometry.radius.*-0.24 cm.*length > 0")


def test_unknown_key_suggests_the_right_one():
    _error(lambda d: d["geometry"].update(raduis="0.2 cm"), r"unknown key 'geometry.raduis'.*did you mean 'geometry.radius'")


def test_wrong_unit_kind():
    _error(lambda d: d["impact"].update(velocity="100 kg"), r"impact.velocity.*100 kg.*not a velocity")


def test_unparseable_unit():
    _error(lambda d: d["impact"].update(velocity="100 furlongs per blink"), r"impact.velocity.*cannot parse")


def test_missing_eos_parameter():
    _error(lambda d: d["material"]["eos"].pop("gamma0"), r"missing key 'material.eos.gamma0'")


def test_courant_outside_unit_interval():
    _error(lambda d: d["sph"].update(courant=1.5), r"sph.courant.*1.5.*\[0.001, 1\]")


def test_end_time_not_positive():
    _error(lambda d: d["sph"].update(t_end="0 us"), r"sph.t_end.*time > 0")


def test_probe_outside_the_body():
    _error(lambda d: d["probes"].append({"name": "out", "r": "0.3 cm", "z": "0.1 cm"}), r"out.*outside the body")


def test_snapshot_outside_the_run():
    _error(lambda d: d["sph"].update(snapshots=["95 us"]), r"sph.snapshots.*95.*\[0, sph.t_end")


def test_wrong_type():
    _error(lambda d: d["sph"].update(resolution="two"), r"sph.resolution.*'two'.*integer")


def test_override_is_checked_like_the_file():
    with pytest.raises(CaseError, match=r"sph.courant.*0.0"):
        load_case(PAPER, {"sph.courant": 0.0})


def test_cli_bad_case_exits_2_and_writes_no_record(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "sph", "run", str(PAPER), "--out", str(out),
                           "--set", "geometry.radius=-1"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "geometry.radius" in proc.stderr and "-1" in proc.stderr
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("sets, words", [
    (["material.density=\"1e-300 g/cm^3\""], r"the mass ρ0·πR²H is 1.357\d*e-301 .* material.density = 1e-300"),
    (["impact.velocity=\"1e308 m/s\""], r"the shock speed C \+ S1·u is .*e\+304 .* impact.velocity = 1e\+304"),
    (["sph.layout=lattice", "sph.spacing=\"1e-5 cm\""], r"key 'sph.spacing' has value 1e-05: .* allowed: sph.spacing >= "),
], ids=["density", "velocity", "spacing"])
def test_a_value_whose_derived_scales_cannot_be_computed_is_refused_at_load(tmp_path, sets, words):
    """Issue 40, bad values 13: a density of 1e-300 g/cm³ gave a SystemError traceback, a speed of
    1e308 m/s ran and wrote a failed record, and a tiny lattice spacing was blamed on
    sph.resolution. Each is exit 2 with one line naming the key at load, and no record: a
    derived scale (mass, shock speed, plateau, energy, crossing time) outside
    [√(smallest normal), √(largest double)] makes products of two not representable."""
    import re

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "sph", "run", str(PAPER), "--out", str(out), "--t-end", "0.05",
                           *[a for s in sets for a in ("--set", s)]], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2 and re.search(words, proc.stderr), proc.stderr
    assert proc.stderr.count("\n") == 1 and not list(tmp_path.iterdir())


def test_numba_threads_that_are_not_a_count_are_one_line_and_exit_2(tmp_path):
    """Issue 40, 13: NUMBA_NUM_THREADS=0 gave a traceback from Numba's import."""
    import os

    proc = subprocess.run([sys.executable, "-m", "sph", "run", str(PAPER), "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, cwd=ROOT, env=dict(os.environ, NUMBA_NUM_THREADS="0"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "NUMBA_NUM_THREADS has value '0'; allowed: a whole number > 0" in proc.stderr
    assert not list(tmp_path.iterdir())

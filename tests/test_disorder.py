"""The open question's disorder measure, its power and its rule (comparisons/analyses/disorder.py,
comparisons/analyses/open_question.py, design §6 "The open question: disorder and its power"),
on synthetic lines whose disorder is known by construction, and the paper's particles in the record."""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from comparisons.analyses.disorder import (PAPER_LINES, alternating_tangling, block_bootstrap,
                                           correlated_noise, declarations, disorder_series, family_disorder,
                                           noise_floor, paper_amplitude, power_of)
from comparisons.analyses.open_question import (NUMERICAL, PHYSICAL, UNDECIDED, physical_criterion, tables,
                                                verdict)
from comparisons.vv.checks import load_tolerances

U0 = 0.01                               # cm/µs: the paper's 100 m/s
R0 = (0.0, 0.05, 0.095, 0.14, 0.185, 0.23)


def _record(spacing, levels_v, t_end=60.0, noise=0.0, seed=0, radii=None):
    """A record whose six paper lines have v_r = levels_v[i]·u0 (+ white noise of rms `noise`·u0)
    and u_r its time integral, at `spacing`; its bottom layer is the same six lines."""
    t = np.arange(0.0, t_end + 1e-9, 0.005)
    rng = np.random.default_rng(seed)
    data = {"t": t}
    for p, v, r0 in zip(PAPER_LINES, levels_v, R0):
        vr = v * U0 + noise * U0 * rng.standard_normal(t.size)
        for suffix in ("vr", "particle.vr", "ring.vr"):
            data[f"{p}.{suffix}"] = vr
        for suffix in ("ur", "particle.ur", "ring.ur"):
            data[f"{p}.{suffix}"] = v * U0 * t
    for k, p in enumerate(PAPER_LINES):
        data[f"layer_{k:03d}.vr"], data[f"layer_{k:03d}.ur"] = data[f"{p}.vr"], data[f"{p}.ur"]
    summary = {"method": "sph", "spacing": spacing, "resolved_case": {"values": {"impact.velocity": U0}},
               "probes": {p: {"r0": r0, "particle_r0": r0} for p, r0 in zip(PAPER_LINES, R0)},
               "layer": {"names": [f"layer_{k:03d}" for k in range(6)], "r0": list(R0), "z0": 0.0234375}}
    return pd.DataFrame(data), summary


ORDERED = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)       # each line slower than the next one out: the spreading order


@pytest.fixture(scope="module")
def decl():
    return declarations(load_tolerances())


def test_the_disorder_of_ordered_and_of_inverted_lines():
    """D = Σ max(0, v_i − v_{i+1})/u0: 0 for ordered lines; one pair inverted by 0.3 u0 gives 0.3; the
    lines reversed give the sum of every separation, (1.0 − 0)/u0 = 1."""
    V = np.array(ORDERED)[:, None] * U0 * np.ones((1, 3))
    assert np.all(disorder_series(V, U0) == 0.0)
    W = V.copy()
    W[2] += 0.5 * U0                          # p8 at 0.9 u0, above p21's 0.6 by 0.3
    # (only neighbours count: p8's 0.9 is above p39's 0.8 too, but p21 lies between them)
    assert disorder_series(W, U0) == pytest.approx(np.full(3, 0.3), rel=1e-12)
    assert disorder_series(V[::-1], U0) == pytest.approx(np.full(3, 1.0), rel=1e-12)


def test_the_noise_floor_is_the_rectified_gaussian():
    """E[max(0, −δ − ε)] − max(0, −δ), ε ~ N(0, σ²): σ/√(2π) at δ = 0 (the half-normal's mean), and
    below 1e-6 σ for lines 6σ apart."""
    sigma = np.array([0.1])
    assert noise_floor(np.zeros((1, 1)), sigma)[0] == pytest.approx(0.1 / math.sqrt(2 * math.pi), rel=1e-12)
    assert noise_floor(np.full((1, 1), 0.6), sigma)[0] < 1e-7


def test_the_block_bootstrap_of_white_noise_gives_the_mean_s_interval():
    """For independent samples the 95 % half-width of the mean is 1.96σ/√n; 1000 replicates
    estimate it within 10 % (the replicates' own scatter is about 2 %)."""
    x = np.random.default_rng(3).standard_normal(4000)
    assert block_bootstrap(x, 1, 1000) == pytest.approx(1.96 / math.sqrt(4000), rel=0.1)


def test_ordered_noisy_lines_show_no_disorder_and_levels_give_the_discretisation_term(decl):
    """Lines 0.2 u0 apart with noise of 0.01 u0 (20σ apart): no disorder beyond U in any window,
    at three levels whose X̄ is 0 up to the floor; U carries its discretisation term."""
    records = [_record(s, ORDERED, noise=0.01, seed=k) for k, s in enumerate((0.04, 0.02, 0.01))]
    for w in family_disorder(records, "particles", decl):
        assert w.detected is False and w.crossings == 0
        assert w.U_num is not None and w.U >= w.U_time


def test_synthetic_tangling_of_the_papers_size_is_detected_and_noise_alone_is_not(decl):
    """The power (tolerances.toml [open_question]): the alternating tangling at Fig. 7's size
    (paper_amplitude: the widest pair's separation, 0.2 u0 here) is told apart in 80 % of the
    trials in every window, so the power is at most that size. The negative control: the same
    family without tangling, white noise of 0.01 u0 taken for the injection, is told apart in none."""
    records = [_record(0.01, ORDERED, noise=0.01, seed=k) for k in range(2)]
    small = dict(decl, power_trials=5, bootstrap=200)
    paper = [paper_amplitude(records, "particles", w) for w in decl["windows"]]
    # The widest mean separation is 0.2 u0 up to the noise's mean over ≥ 2000 samples: 0.014/√2000 ≈ 3e-4, 6σ = 0.002.
    assert paper == pytest.approx([0.2] * 4, abs=0.002)
    power = power_of(records, "particles", small,
                     lambda a, k: alternating_tangling(a, decl["paper_rate"], 2 * math.pi * k / 5))
    assert all(p is not None and p <= a for p, a in zip(power, paper)), power
    control = power_of(records, "particles", dict(small, power_amplitudes=[0.01]),
                       lambda a, k: correlated_noise(a, 0.001, 7 + k))
    assert control == [None] * 4


def _fd(X, U, detected, klass="monotone convergent", u_num=0.01, levels=3):
    from comparisons.analyses.disorder import FamilyDisorder

    return FamilyDisorder("10-25", 10.0, 25.0, X, X, U, U, u_num, None, klass, [(0.0, 1, X)] * levels, 0, 0, [],
                          detected)


def test_the_rule_decides_each_case_and_says_when_it_cannot():
    """The declared rule (open_question.py), the mesh asked first inside the horizon: disorder on
    the mesh that the SPH does not exceed by U_max over its whole interval is physical, also
    where the SPH shows less (it damps the tangling, it does not make it); SPH disorder beyond
    the mesh's by more than U_max is numerical; an ordered mesh on which a Fig. 7-size tangling
    would show makes the paper's tangling numerical, whatever the SPH's U; an interval across
    U_max, a mesh's power above that size, an unknown SPH U beside a disordered mesh, or one
    level after the horizon cannot decide."""
    crit = {"inversions": 1, "thickening": 1, "persists": 1, "numerical": 0, "testable": True}
    assert verdict(_fd(0.10, 0.01, True), _fd(0.10, 0.01, True), 0.05, 0.05, 0.2, crit, 0.05)[0] == PHYSICAL
    # E = −0.08 ± 0.014: the whole interval is below U_max = 0.05.
    assert verdict(_fd(0.02, 0.01, True), _fd(0.10, 0.01, True), 0.05, 0.05, 0.2, crit, 0.05)[0] == PHYSICAL
    assert verdict(_fd(0.30, 0.01, True), _fd(0.10, 0.01, True), 0.05, 0.05, 0.2, crit, 0.05)[0] == NUMERICAL
    # E = 0.04 ± 0.032: from 0.008 to 0.072, across U_max.
    assert verdict(_fd(0.14, 0.03, True), _fd(0.10, 0.01, True), 0.05, 0.05, 0.2, crit, 0.05)[0] == UNDECIDED
    assert verdict(_fd(0.01, 0.01, False), _fd(0.0, 0.005, False), 0.05, 0.05, 0.2, crit, 0.05)[0] == NUMERICAL
    unknown = _fd(0.05, None, None, klass="divergent", u_num=None)
    assert verdict(unknown, _fd(0.0, 0.005, False), None, 0.05, 0.2, crit, 0.05)[0] == NUMERICAL
    assert verdict(unknown, _fd(0.10, 0.01, True), None, 0.05, 0.2, crit, 0.05)[0] == UNDECIDED
    assert verdict(_fd(0.01, 0.01, False), _fd(0.0, 0.005, False), 0.05, 0.5, 0.2, crit, 0.05)[0] == UNDECIDED
    assert verdict(_fd(0.10, 0.01, True, levels=1, u_num=None), None, 0.05, None, 0.2, crit, 0.05)[0] == UNDECIDED
    bad = dict(crit, numerical=1, thickening=0, persists=0)
    assert verdict(_fd(0.10, 0.01, True), None, 0.05, None, 0.2, bad, 0.05)[0] == NUMERICAL
    assert verdict(_fd(0.10, 0.01, True), None, 0.05, None, 0.2, crit, 0.05)[0] == PHYSICAL


def test_a_decision_with_the_mesh_stands_only_if_its_negative_control_fails_it():
    """open_question.controls: Fig. 7's tangling put into the SPH's records must take a physical
    verdict away (the SPH then adds more than U_max), and put into the mesh's it must take a
    numerical one away (the mesh then shows disorder); a control that leaves the verdict as it
    was has not failed it."""
    from comparisons.analyses.open_question import controls

    crit = {"inversions": 1, "thickening": 1, "persists": 1, "numerical": 0, "testable": True}
    S, R = _fd(0.10, 0.01, True), _fd(0.10, 0.01, True)
    assert controls(PHYSICAL, S, R, _fd(0.60, 0.02, True), None, 0.05, 0.05, 0.2, crit, 0.05)["failed"]
    assert not controls(PHYSICAL, S, R, S, None, 0.05, 0.05, 0.2, crit, 0.05)["failed"]
    ordered = _fd(0.0, 0.005, False)
    assert controls(NUMERICAL, S, ordered, None, _fd(0.5, 0.02, True), 0.05, 0.05, 0.2, crit, 0.05)["failed"]
    assert not controls(NUMERICAL, S, ordered, None, ordered, 0.05, 0.05, 0.2, crit, 0.05)["failed"]
    assert controls(UNDECIDED, S, R, S, R, 0.05, 0.05, 0.2, crit, 0.05) is None


def test_the_layers_disorder_tends_to_the_profiles_total_decrease():
    """disorder.py: over a layer of n lines sampling a smooth v_r(r) the sum over inverted pairs
    telescopes, so D = Σ max(0, v_i − v_{i+1}) is the profile's total decrease, whatever the line
    count. v_r = u0·(r/R + 0.3·sin θ), θ = 3πr/R, falls where 1 + 0.9π·cos θ < 0, on
    (θ1, 2π − θ1) and (2π + θ1, 3π], by 0.3·(sin a − sin b) − (b − a)/(3π) over each (a, b).
    The samples miss only the top of a fall between the samples either side of its maximum
    (≤ max|v''|·Δr²/2 each, v'' = −2.7π²·sin θ·u0/R²), which bounds the tolerance: it falls as
    Δr², and at 32, 128 and 512 lines D must be within it."""
    u0 = 1.0
    theta1 = math.acos(-1.0 / (0.9 * math.pi))
    falls = [(theta1, 2 * math.pi - theta1), (2 * math.pi + theta1, 3 * math.pi)]
    exact = sum(0.3 * (math.sin(a) - math.sin(b)) - (b - a) / (3 * math.pi) for a, b in falls) * u0
    assert exact > 0.3                                   # a fall of a third of u0: not a vanishing case
    for n in (32, 128, 512):
        r = np.linspace(0.0, 1.0, n)
        v = (r + 0.3 * np.sin(3 * math.pi * r))[:, None] * np.ones((1, 3))
        dr = 1.0 / (n - 1)
        tolerance = 2 * 0.5 * 2.7 * math.pi ** 2 * dr ** 2
        assert disorder_series(v, u0)[0] == pytest.approx(exact, abs=tolerance), n


def test_the_tangling_put_into_a_layer_is_the_six_lines_field_sampled_finer():
    """disorder.py alternating_tangling with layer_signs: at the paper's six radii a layer's lines
    swing exactly as the six lines do (±1, alternating), and between two of them by the linear
    field between (0 at the midpoint of 0.05 and 0.095 cm), so a finer layer is given the same
    tangling of the flow, not one alternating from line to line."""
    from comparisons.analyses.disorder import layer_signs

    radii = [0.0, 0.05, 0.0725, 0.095, 0.14, 0.185, 0.23, 0.238]
    summary = {"probes": {p: {"r0": r0} for p, r0 in zip(PAPER_LINES, R0)},
               "layer": {"names": [f"layer_{k:03d}" for k in range(len(radii))], "r0": radii}}
    assert layer_signs(summary).tolist() == pytest.approx([1.0, -1.0, 0.0, 1.0, -1.0, 1.0, -1.0, -1.0])
    t = np.array([5.0])
    six = alternating_tangling(0.1, 0.05, 0.0)(t, np.zeros((6, 1)), U0)
    layer = alternating_tangling(0.1, 0.05, 0.0)(t, np.zeros((len(radii), 1)), U0, layer_signs(summary))
    assert layer[[0, 1, 3, 4, 5, 6], 0] == pytest.approx(six[:, 0])


def test_the_bottom_layer_is_the_lowest_row_one_per_ring_in_each_method():
    """sph/probes.py bottom_layer: in the paper's 1472-particle layout the lowest row's particle
    nearest azimuth 0 of each ring is the paper's own particle 1, 2, 8, 21, 39, 63 (the probes'
    particles); in r–z at resolution 2 it is every particle of the lowest row, by radius.
    reference_fem/probes.py bottom_layer: a tracer at each lowest element's centre. The record
    contract asks each name's u_r and v_r."""
    from impact.case import load_case
    from impact.contract import required_columns
    from reference_fem.mesh import build_mesh
    from reference_fem.probes import bottom_layer as mesh_layer
    from sph.layout import build_layout, build_rz_layout
    from sph.probes import ProbeTable

    case = load_case("cases/paper.toml")
    layout = build_layout(case)
    table = ProbeTable(case.probes, case.radius, case.rho0, layout.position)
    assert table.layer.tolist() == table.particle[:6].tolist()
    rz = load_case("cases/paper.toml", {"sph.geometry": "axisymmetric", "sph.resolution": 2})
    rz_layout = build_rz_layout(rz)
    rz_table = ProbeTable(rz.probes, rz.radius, rz.rho0, rz_layout.position, axisymmetric=True)
    z = rz_layout.position[:, 2]
    lowest = np.flatnonzero(np.isclose(z, z.min()))
    assert sorted(rz_table.layer.tolist()) == sorted(lowest.tolist()) and np.all(np.diff(rz_table.layer_r0) > 0)
    mesh = build_mesh(case)
    layer = mesh_layer(mesh)
    dr, dz = mesh.element_size
    assert len(layer) == mesh.shape[0]
    assert [pp.r0 for pp in layer] == pytest.approx([(i + 0.5) * dr for i in range(mesh.shape[0])])
    assert {pp.z0 for pp in layer} == {0.5 * dz}
    columns = required_columns({"method": "fem", "probes": {}, "layer": {"names": [pp.name for pp in layer]}})
    assert {f"{layer[0].name}.ur", f"{layer[-1].name}.vr"} <= set(columns)
    # The summary's `layer` is typed (contract.py SUMMARY_TYPES): the reader refuses another
    # value by name instead of failing on it.
    from impact.contract import SUMMARY_TYPES

    written = rz_table.layer_summary()
    assert SUMMARY_TYPES["layer"](written)
    assert not SUMMARY_TYPES["layer"](True)
    assert not SUMMARY_TYPES["layer"](dict(written, r0=written["r0"][:-1]))


def test_an_inversion_that_thickens_the_sheet_passes_the_physical_criterion_and_one_that_thins_does_not(decl):
    """ḣ/h = −(∂u_r/∂r + u_r/r). At 15 µs p8 (r ≈ 0.155 cm) overtakes p21 (r ≈ 0.23 cm, 0.6 u0):
    at 1.4 u0 the pair's ∂u_r/∂r ≈ −0.008/0.075 ≈ −0.11 /µs outweighs the hoop stretch
    ū_r/r̄ ≈ 0.01/0.19 ≈ 0.05 /µs, so the sheet between them thickens, and the same record as
    the finer level has it too: physical. At 0.7 u0 the overtaking compresses by −0.013 /µs
    against a hoop stretch of 0.034 /µs: the sheet thins, and with no finer level it is numerical."""
    t = np.arange(0.0, 25.0 + 1e-9, 0.005)

    def record(overtake):
        h, s = _record(0.01, ORDERED, t_end=25.0)
        h["p8.particle.vr"] = np.where(t > 15.0, overtake, 0.4) * U0
        return h, s
    window = ("10-25", 10.0, 25.0)
    thick = physical_criterion(record(1.4), record(1.4), "particles", window, decl)
    assert (thick["inversions"], thick["thickening"], thick["persists"], thick["numerical"]) == (1, 1, 1, 0)
    thin = physical_criterion(record(0.7), None, "particles", window, decl)
    assert (thin["inversions"], thin["thickening"], thin["numerical"], thin["testable"]) == (1, 0, 1, False)


def test_the_command_writes_the_declared_fields_and_refuses_a_missing_record(paper_run_res1, tmp_path, capsys):
    """`jetbench tangling RUN ... --json FILE` (comparisons/tangling.py) on the paper case to 10.95 µs:
    one object per window and line set with the fields window, D, U, crossings, detected and
    lines; the 0–10 µs window is measured (D ≥ 0, U > 0), the others, less than half covered, are
    not (None). A directory without a record is an error naming it, exit 2, and no file."""
    from comparisons.tangling import main

    out = tmp_path / "rows.json"
    assert main([str(paper_run_res1[1]), "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert {(r["window"], r["lines"]) for r in rows} == {(w, ls) for w in ("0-10", "10-25", "25-40", "40-60")
                                                         for ls in ("particles", "tracers", "ring means", "layer")}
    for r in rows:
        assert {"window", "D", "U", "crossings", "detected", "lines"} <= set(r)
        if r["window"] == "0-10":
            assert r["D"] >= 0.0 and r["U"] > 0.0 and isinstance(r["detected"], bool) and r["crossings"] >= 0
        else:
            assert r["D"] is None and r["detected"] is None
    missing = tmp_path / "missing.json"
    assert main([str(tmp_path / "nothing"), "--json", str(missing)]) == 2
    assert "nothing" in capsys.readouterr().err and not missing.exists()


def test_the_record_follows_the_papers_particle_8(paper_run_res1):
    """The SPH record's `p8.particle.ur|vr` (sph/probes.py): the paper's particle 8 itself, which
    starts at the probe's point (u_r = 0 at t = 0) and, in the impact phase's radial spreading,
    moves out with the tracer at that point to within a particle spacing by 10.95 µs."""
    from impact.reading import read_history

    _, out, summary = paper_run_res1
    h = read_history(out)
    assert h["p8.particle.ur"].iloc[0] == 0.0
    assert abs(h["p8.particle.ur"].iloc[-1] - h["p8.ur"].iloc[-1]) < summary["spacing"]


def test_the_papers_particles_are_followed_from_the_paper_layout():
    """sph/probes.py: in the paper's layout the particle nearest each bottom probe at t = 0 is the
    paper's own (design §1: the probes sit on the layout's rings), so its r0 is the probe's to
    round-off; the record's columns are the contract's."""
    from impact.case import load_case
    from impact.contract import PARTICLE_QUANTITIES, required_columns
    from sph.layout import build_layout
    from sph.probes import ProbeTable

    case = load_case("cases/paper.toml")
    layout = build_layout(case)
    table = ProbeTable(case.probes, case.radius, case.rho0, layout.position)
    summary = table.summary()
    for p in PAPER_LINES:
        assert summary[p]["particle_r0"] == pytest.approx(summary[p]["r0"], abs=1e-12)
    columns = required_columns({"method": "sph", "probes": summary})
    assert {f"p8.particle.{q}" for q in PARTICLE_QUANTITIES} <= set(columns)
    assert set(table.particle_columns) <= set(columns)


def test_a_study_without_its_study_csv_is_refused_by_name_and_nothing_is_written(tmp_path, capsys):
    """comparisons/analyses/open_question.py: a --sph-study that has not finished (no study.csv yet)
    is an error naming the file, exit 2, and no result that looks complete."""
    from comparisons.analyses.open_question import main

    out = tmp_path / "verdict"
    assert main(["--sph-study", str(tmp_path / "half_run"), "--out", str(out)]) == 2
    assert "half_run/study.csv" in capsys.readouterr().err
    assert not out.exists()


def test_the_windows_are_judged_end_to_end_on_ordered_lines(decl):
    """open_question.judge_windows over whole families: ordered lines (0.2 u0 apart, noise 0.01 u0)
    in three SPH levels and an ordered mesh. Inside the horizon (25 µs) the mesh shows no disorder
    while a tangling below Fig. 7's size (0.15 u0 against 0.2 u0, the widest separation: its swing
    of 0.3 u0 inverts every pair) is told apart on it, so the paper's tangling is not in the flow:
    numerical, in every line set."""
    from comparisons.analyses.open_question import judge_windows

    small = dict(decl, power_trials=3, bootstrap=100, power_amplitudes=[0.15])
    sph = [_record(s, ORDERED, noise=0.01, seed=k) for k, s in enumerate((0.04, 0.02, 0.01))]
    ale = []
    for k, s in enumerate((0.02, 0.01, 0.005)):
        h, summary = _record(s, ORDERED, noise=0.001, seed=10 + k)
        ale.append((h, dict(summary, method="fem", element_size=[s, s])))
    rows = judge_windows(sph, ale, 25.0, small, {"sph": 1.0, "fem": 1.0})
    assert [w["within_horizon"] for w in rows] == [True, True, False, False]
    for w in rows[:2]:
        assert set(w["line_sets"]) == {"particles", "tracers", "ring means", "layer"}
        assert {r["verdict"] for r in w["line_sets"].values()} == {NUMERICAL}, w["line_sets"]["particles"]["reasons"]
        # Each decision's negative control, Fig. 7's tangling put into the mesh's records, failed it.
        assert all(r["control"]["failed"] for r in w["line_sets"].values())
    # The reports' open-question section (mesh_reference.verdict_lines) gives each window's verdict
    # and, per window and line set, the table with the control's outcome.
    from comparisons.analyses.mesh_reference import verdict_lines

    section = verdict_lines({"t_ref": 25.0, "u_max": small["u_max"], "windows": rows})
    assert "0-10 µs numerical; 10-25 µs numerical" in section[0]
    assert sum(line.startswith("| 0-10 µs |") for line in section) == 4
    assert any("(failed it)" in line for line in section)

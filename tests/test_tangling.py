"""The open-question measure and verdict (comparisons/analyses/tangling.py) on synthetic histories
whose crossings are known by construction."""
import json

import numpy as np
import pytest
import pandas as pd

from comparisons.analyses.tangling import LINE_PROBES, crossing_rate_over


def _history(t_end, crossing_period=None):
    """Five v_r lines, ordered; with `crossing_period` the first two swap every half
    period (a sine difference), so they cross twice per period."""
    t = np.linspace(0.0, t_end, 20001)
    data = {"t": t}
    for k, p in enumerate(LINE_PROBES):
        data[f"{p}.vr"] = 0.001 * (k + 1) + 0.0 * t
    if crossing_period:
        mid = 0.5 * (data["p2.vr"] + data["p8.vr"])
        swing = 0.001 * np.sin(2 * np.pi * t / crossing_period + 0.3)
        data["p2.vr"], data["p8.vr"] = mid + swing, mid - swing
    return pd.DataFrame(data)


def test_crossing_rate_counts_known_crossings():
    # Period 2 µs: 2 crossings per period = 1 per µs, over the 50 µs of 10–60 µs (±1 crossing
    # at the window's ends, so within 2/50 per µs).
    rate, covered = crossing_rate_over(_history(90.0, crossing_period=2.0))
    assert abs(covered - 50.0) < 0.01
    assert abs(rate - 1.0) <= 2.0 / 50.0
    rate, _ = crossing_rate_over(_history(90.0))
    assert rate == 0.0
    # A run that ends before the window measures nothing.
    assert crossing_rate_over(_history(9.0)) == (None, 0.0)


def test_the_order_index_is_kendalls_tau_of_the_rings():
    """Ordered rings give τ = 1, reversed −1, and one swapped neighbouring pair of five loses
    2 of the 10 pairs' agreement: τ = (9 − 1)/10 = 0.8 (Kendall's τ-a, here scipy's too)."""
    from scipy.stats import kendalltau

    from comparisons.analyses.tangling import order_index

    ordered = [np.full(3, v) for v in (1.0, 2.0, 3.0, 4.0, 5.0)]
    assert (order_index(ordered) == 1.0).all() and (order_index(ordered[::-1]) == -1.0).all()
    swapped = [ordered[1], ordered[0], *ordered[2:]]
    assert np.allclose(order_index(swapped), 0.8)
    assert np.isclose(order_index(swapped)[0], kendalltau(range(5), [l[0] for l in swapped]).statistic)


def test_crossings_beyond_a_band_ignore_wobble_and_do_not_depend_on_the_sampling():
    """Two lines whose difference is 1.0·sin(2πt/4) + a 0.2 wobble at a high frequency, over
    0.1–10.1 µs: with a band of 0.5 the slow sine crosses at 2, 4, 6 and 8 µs, whatever the
    sampling (its zero at 10 µs is no crossing: the difference does not clear the band again
    before the record ends); with no band every wobble through zero counts too."""
    from comparisons.analyses.tangling import crossings_beyond

    counts = {}
    for n in (2001, 20001):
        t = np.linspace(0.0, 10.0, n) + 0.1
        d = np.sin(2 * np.pi * t / 4.0) + 0.2 * np.sin(2 * np.pi * t * 7.3)
        crossings = crossings_beyond(t, d, np.zeros_like(d), 0.5)
        assert len(crossings) == 4, (n, crossings)
        # Each is placed at the last zero before the band is cleared: within a wobble (0.2 of
        # the slope 2π/4 per µs: 0.13 µs) of the slow zeros.
        assert np.abs(crossings - np.array([2.0, 4.0, 6.0, 8.0])).max() < 0.13
        counts[n] = len(crossings_beyond(t, d, np.zeros_like(d), 0.0))
    assert counts[2001] > 4 and counts[20001] >= counts[2001]


def test_the_ensemble_band_is_three_sigmas_of_the_members_differences():
    from comparisons.analyses.tangling import ensemble_band

    rng = np.random.default_rng(1)
    base = [np.full(400, v) for v in (1.0, 2.0, 3.0)]
    members = [[line + rng.normal(0.0, 0.01, 400) for line in base] for _ in range(40)]
    band = ensemble_band(members)
    # Each difference of two independent lines of σ 0.01 has σ 0.01·√2: 3σ = 0.0424, to the
    # sampling error of 40 members (a few per cent).
    assert band.shape == (2,) and np.allclose(band, 3 * 0.01 * np.sqrt(2), rtol=0.05)
    with pytest.raises(ValueError, match="two members"):
        ensemble_band(members[:1])


# The ensemble observables and the declared rule (comparisons/analyses/tangling.py: ensemble_observables,
# decide_open_question), on synthetic members whose crossings are known by construction.
def _members(n, swing, noise, seed=0, t_end=60.0, swap=True):
    """n members of five ordered ring lines 1 m/s apart (0.0001 cm/µs), the first two swapping
    about their mean with amplitude `swing` (below 1.5 gaps: they meet no third line) and period
    5 µs (two crossings per period: 0.4/µs), each member's lines shifted by a constant of size
    `noise` (its round-off seed)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, t_end, 6001)
    out = []
    for _ in range(n):
        data = {"t": t}
        for k, p in enumerate(LINE_PROBES):
            data[f"{p}.ring.vr"] = 0.0001 * (k + 1) + 0.0 * t
        if swap:
            mid = 0.5 * (data["p2.ring.vr"] + data["p8.ring.vr"])
            wave = swing * np.sin(2 * np.pi * t / 5.0 + 0.3)
            data["p2.ring.vr"], data["p8.ring.vr"] = mid + wave, mid - wave
        for p in LINE_PROBES:
            data[f"{p}.ring.vr"] = data[f"{p}.ring.vr"] + noise * rng.standard_normal()
        out.append(pd.DataFrame(data))
    return out


def test_ensemble_crossings_clear_the_band_and_a_wobble_inside_it_does_not():
    from comparisons.analyses.tangling import ensemble_observables

    # Swapping lines (amplitude one gap): 2 crossings per 5 µs over the 50 µs window = 0.4/µs,
    # within one crossing at either end of the window.
    rate, disorder = ensemble_observables(_members(6, 0.0001, 1e-6))
    assert rate.n == 6 and abs(rate.mean - 0.4) <= 2 / 50 and rate.usable
    assert 0.0 < disorder.mean < 0.5        # ordered except while the first two are swapped
    # The same wobble well inside the ensemble's band (3 sigma of members 2e-4 apart): no crossing.
    rate, _ = ensemble_observables(_members(6, 0.00003, 2e-4))
    assert rate.mean == 0.0
    # Ordered lines: no crossing, no disorder.
    rate, disorder = ensemble_observables(_members(4, 0.0, 1e-6, swap=False))
    assert rate.mean == 0.0 and disorder.mean == 0.0
    # One member has no ensemble band: not usable, never a decision.
    rate, _ = ensemble_observables(_members(1, 0.0001, 1e-6))
    assert not rate.usable


def _e(mean, spread, n=10, covered=50.0):
    from comparisons.analyses.tangling import Estimate

    return Estimate(mean + spread * np.linspace(-1, 1, n), covered)


def test_the_open_question_rule_decides_each_case_and_says_when_it_cannot():
    from comparisons.analyses.tangling import decide_open_question as decide

    converged = [(1, _e(0.9, 0.01)), (2, _e(1.0, 0.01)), (4, _e(1.02, 0.01))]
    options = [("riemann@4", _e(1.02, 0.01)), ("cubic_spline@4", _e(1.01, 0.01))]
    shows = [("ALE 0.01 cm", _e(1.0, 0.05))]
    word, (mean, u), power, _ = decide(converged, options, None, shows)
    assert word == "physical" and mean == pytest.approx(1.02) and power == pytest.approx(3 * u)
    # Negative controls of "physical": each single change must take the verdict away.
    assert decide(converged, options + [("delta_sph@4", _e(0.5, 0.01))], None, shows)[0] == "numerical"
    assert decide(converged, options, None, [("ALE 0.01 cm", _e(0.0, 0.01))])[0] == "undecided"
    assert decide(converged[:2], options, None, shows)[0] == "undecided"        # two levels: not converged
    assert decide(converged, (), None, shows)[0] == "undecided"                 # no option run: not shown insensitive
    # Falls with resolution: numerical.
    falling = [(1, _e(2.0, 0.05)), (2, _e(1.0, 0.05)), (4, _e(0.3, 0.05))]
    assert decide(falling)[0] == "numerical"
    # Only the printed scheme tangles: an artefact of it; nothing tangles at all: ordered.
    flat = [(1, _e(0.0, 0.01)), (2, _e(0.0, 0.01)), (4, _e(0.0, 0.01))]
    assert decide(flat, options[:0], (1, _e(0.8, 0.02)))[0] == "artefact of the printed scheme"
    assert decide(flat, [("riemann@4", _e(0.0, 0.01))], (1, _e(0.0, 0.01)))[0] == "ordered"
    assert decide(flat)[0] == "undecided"          # the printed scheme not run: its cause not asked
    # The printed scheme's runs ended before covering half the window: they cannot say "ordered".
    assert decide(flat, (), (1, _e(0.0, 0.01, covered=14.0)))[0] == "undecided"
    # A corrected family outside the default's (the 3D SPH) that tangles: not the printed scheme's alone.
    assert decide(flat, (), (1, _e(0.8, 0.02)), others=[("3D res 1", _e(0.8, 0.02))])[0] == "undecided"
    # Too few members at a level: undecided, whatever the numbers.
    thin = [(1, _e(0.9, 0.01)), (2, _e(1.0, 0.01, n=1)), (4, _e(1.02, 0.01))]
    assert decide(thin, options, None, shows)[0] == "undecided"


def test_a_count_every_member_shares_carries_one_crossing_of_uncertainty_not_zero():
    """The rule's amendment (comparisons/analyses/tangling.py): a crossing rate that every member shares
    has a zero interval; its U is one crossing over the window covered, and a family's finer
    level carries its change from the coarser one. Neither may hide a rate that is there."""
    from comparisons.analyses.tangling import Estimate, ensemble_observables
    from comparisons.analyses.tangling import decide_open_question as decide

    # Identical members (no seed noise): the interval is exactly 0, U is 1/50 µs⁻¹.
    rate, _ = ensemble_observables(_members(4, 0.0001, 0.0))
    assert rate.ci == 0.0 and rate.u == pytest.approx(1.0 / rate.covered)

    def shared(rate):
        return Estimate([rate] * 10, 50.0, floor=1.0 / 50.0)

    flat = [(2, shared(0.0)), (4, shared(0.0)), (8, shared(0.0))]
    printed_ordered = ("printed", shared(0.0))
    word, (_, u), power, _ = decide(flat, [("riemann@4", shared(0.0))], printed_ordered)
    # Power: three crossings per member over the window (3 × 1/50), where the zero interval gave 0.
    assert word == "ordered" and u == pytest.approx(0.02) and power == pytest.approx(0.06)
    # Two crossings over the window in every member at the 3D's finer level, none at its coarser
    # (the 3D lattice's resolutions 1 and 2): within U = √(0.02² + 0.04²) of ordered.
    few = [("lattice3d_res1", shared(0.0)), ("lattice3d_res2", shared(0.04))]
    assert decide(flat, [("riemann@4", shared(0.0))], printed_ordered, others=few)[0] == "ordered"
    # Negative controls: a shared rate of 0.4/µs (20 crossings a window) still shows, in a 3D
    # family and in the default's own levels (converged, insensitive: physical).
    many = [("lattice3d_res1", shared(0.4)), ("lattice3d_res2", shared(0.4))]
    assert decide(flat, [("riemann@4", shared(0.0))], printed_ordered, others=many)[0] == "undecided"
    tangled = [(2, shared(0.4)), (4, shared(0.4)), (8, shared(0.4))]
    assert decide(tangled, [("riemann@4", shared(0.4))], None, [("ALE", shared(0.4))])[0] == "physical"


def test_a_family_whose_members_all_ended_early_is_shown_but_never_decides():
    """comparisons/analyses/open_question.py: decide. A family with no complete member is a row of the
    table, from the part its members ran, and the verdict is what it is without it."""
    from comparisons.analyses.open_question import decide

    ordered = {f"rz_default_res{k}": _members(3, 0.0, 1e-6, swap=False) for k in (2, 4, 8)}
    ordered["rz_riemann_res4"] = _members(3, 0.0, 1e-6, swap=False)
    ordered["paper3d_printed_res1"] = _members(3, 0.0, 1e-6, swap=False)
    base = decide(ordered, {}, None)
    # A 3D family that swaps lines at 0.4/µs but stops at 30 µs (20 of the 50 µs window: unusable).
    partial = {"lattice3d_res4": _members(3, 0.0001, 1e-6, t_end=30.0)}
    verdict, interval, power, reasons, rows = decide(ordered, {}, None, partial)
    assert base[0] == verdict == "ordered" and (interval, power, reasons) == base[1:4]
    shown = {name: rate for name, rate, *_ in rows}
    assert shown["lattice3d_res4 (ended early)"].covered == pytest.approx(20.0, abs=0.1)
    assert not shown["lattice3d_res4 (ended early)"].usable


def test_a_prior_result_stands_for_the_families_whose_records_are_absent_and_no_other():
    """comparisons/analyses/open_question.py: prior_rows and decide(prior=...). The estimates a result
    file keeps decide as the histories they came from did (the rule reads only their members,
    mean, U and window covered), a family whose records are given is formed from them, not
    from the prior, and a result that cannot say what window a family covered is refused."""
    from comparisons.analyses.open_question import decide, prior_rows, result_of

    ordered = {f"rz_default_res{k}": _members(3, 0.0, 1e-6, swap=False) for k in (2, 4, 8)}
    ordered["rz_riemann_res4"] = _members(3, 0.0, 1e-6, swap=False)
    ordered["paper3d_printed_res1"] = _members(3, 0.0, 1e-6, swap=False)
    base = decide(ordered, {}, None, source="study A")
    assert base[0] == "ordered"
    result = json.loads(json.dumps(result_of(*base[:4], base[4]), default=float))
    prior = prior_rows(result, "earlier")
    # Round trip: the same verdict, interval, power and reasons from the kept estimates alone.
    assert decide({}, {}, None, prior=prior)[:4] == base[:4]
    # The printed scheme run again here, now swapping lines at 0.4/µs: its records win over the
    # prior's ordered row (negative control: were the prior's row kept, the verdict stays "ordered").
    tangled = {"paper3d_printed_res1": _members(3, 0.0001, 1e-6)}
    verdict, *_, rows = decide(tangled, {}, None, prior=prior, source="here")
    assert verdict == "artefact of the printed scheme"
    assert {name: src for name, *_, src in rows}["paper3d_printed_res1"] == "here"
    assert {name: src for name, *_, src in rows}["rz_default_res8"] == "study A (carried in earlier)"
    # Carried again, the same source: the same command run twice writes the same result.
    carried = decide({}, {}, None, prior=prior)
    again = prior_rows(json.loads(json.dumps(result_of(*carried[:4], carried[4]), default=float)), "later")
    assert {name: src for name, *_, src in again}["rz_default_res8"] == "study A (carried in earlier)"
    # A result written before it kept the window: covered is 1/U where U is the one-crossing floor ...
    old = json.loads(json.dumps(result))
    for f in old["families"].values():
        del f["covered"], f["window"]
    assert decide({}, {}, None, prior=prior_rows(old, "older"))[:4] == base[:4]
    # ... and where the interval set U, the window is unknown: refused, naming the family.
    old["families"]["rz_default_res4"].update(ci=0.5, u=0.5)
    with pytest.raises(ValueError, match="rz_default_res4"):
        prior_rows(old, "older")


def test_a_study_directory_without_its_study_csv_is_refused_by_name_and_nothing_is_written(tmp_path, capsys):
    """comparisons/analyses/open_question.py: a --study that has not finished (no study.csv yet) is a clear
    error naming it, exit 2, and no result that looks complete."""
    from comparisons.analyses.open_question import main

    out = tmp_path / "verdict"
    assert main(["--study", str(tmp_path / "half_run"), "--out", str(out)]) == 2
    assert "half_run: no study.csv" in capsys.readouterr().err
    assert not out.exists()

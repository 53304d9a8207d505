"""The mesh reference's horizon t_ref (comparisons/analyses/horizon.py) on synthetic ensembles whose
spreads, detached mass and mesh order are known by construction."""
import numpy as np
import pandas as pd
import pytest

from comparisons.analyses.horizon import reference_horizon


def _members(n, level, split_at=None, growth=0.0, detach_at=None, t_end=90.0):
    """n member histories of p8.ur = level·t/10 (cm), identical until `split_at`, after which
    member k departs by growth·k·(t − split_at) relative; detached mass a ramp of 0.1 %/µs from
    `detach_at`."""
    t = np.linspace(0.0, t_end, 1801)
    out = []
    for k in range(n):
        ur = level * t / 10.0
        if split_at is not None:
            ur = ur * (1.0 + growth * k * np.clip(t - split_at, 0.0, None))
        det = np.zeros_like(t) if detach_at is None else 0.001 * np.clip(t - detach_at, 0.0, None)
        out.append(pd.DataFrame({"t": t, "p8.ur": ur, "shape.detached_mass": det}))
    return out


def test_the_horizon_is_the_first_condition_met():
    # Monotone meshes (0.05, 0.06, 0.065), no spread, no erosion: the horizon is the end.
    meshes = [(0.02, _members(8, 0.05)), (0.01, _members(8, 0.06)), (0.005, _members(3, 0.065))]
    t_ref, reason, _ = reference_horizon(meshes)
    assert t_ref == pytest.approx(90.0) and "no condition" in reason
    # Members part at 40 µs by 0.1 %/µs each: 8 members span 0.7 %/µs, so 2σ (about 0.49 %/µs
    # of the mean) passes 1 % about 2 µs later.
    meshes[1] = (0.01, _members(8, 0.06, split_at=40.0, growth=0.001))
    t_ref, reason, _ = reference_horizon(meshes)
    assert 41.0 < t_ref < 43.0 and "spread" in reason
    # Erosion takes 1 % of the mass 10 µs after 20 µs, before that.
    meshes[0] = (0.02, _members(8, 0.05, detach_at=20.0))
    t_ref, reason, _ = reference_horizon(meshes)
    assert t_ref == pytest.approx(30.0, abs=0.1) and "detached" in reason


def test_the_mesh_sequence_must_stay_monotone_and_be_judged():
    # The middle mesh overshoots (0.05, 0.07, 0.065): reversed from the first sample on which
    # the differences clear the (zero) spread.
    meshes = [(0.02, _members(8, 0.05)), (0.01, _members(8, 0.07)), (0.005, _members(3, 0.065))]
    t_ref, reason, _ = reference_horizon(meshes)
    assert t_ref < 0.1 and "monotone" in reason
    # The same reversal inside the members' scatter orders nothing: members 20 % apart.
    wide = [(0.02, _members(8, 0.05)), (0.01, _members(8, 0.07, split_at=0.0, growth=0.1)),
            (0.005, _members(3, 0.065, split_at=0.0, growth=0.1))]
    _, reason, _ = reference_horizon(wide)
    assert "monotone" not in reason
    # The finest mesh stops at 50 µs: beyond it the sequence cannot be judged.
    meshes = [(0.02, _members(8, 0.05)), (0.01, _members(8, 0.06)), (0.005, _members(3, 0.065, t_end=50.0))]
    t_ref, reason, _ = reference_horizon(meshes)
    assert t_ref == pytest.approx(50.05, abs=0.06) and "cannot be judged" in reason


def test_an_erosion_ratio_moves_a_measure_only_outside_the_round_off_band():
    """comparisons/analyses/erosion.py: a value outside the default ensemble's mean ± 2σ moves beyond
    round-off; one inside does not; without two members the ensemble cannot say."""
    from comparisons.analyses.erosion import beyond_round_off

    # 10 members evenly in [0.99, 1.01]: mean 1, 2σ = 2·0.00673 (the sample σ of that grid).
    members = np.linspace(0.99, 1.01, 10)
    spread = 2.0 * members.std(ddof=1)
    out, mean, sp = beyond_round_off(1.0 + 1.01 * spread, members)
    assert out is True and mean == pytest.approx(1.0) and sp == pytest.approx(spread)
    assert beyond_round_off(1.0 + 0.99 * spread, members)[0] is False
    # Below 5 members the spread is the range (0.02), taken each side of the mean: [0.98, 1.02],
    # wider than the members, as few members bound little.
    assert beyond_round_off(1.021, [0.99, 1.0, 1.01])[0] is True
    assert beyond_round_off(1.019, [0.99, 1.0, 1.01])[0] is False
    # A member past its run's end (NaN) does not count; one member left cannot decide.
    assert beyond_round_off(2.0, [1.0, float("nan")])[0] is None

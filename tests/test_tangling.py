"""The open-question measure and verdict (comparisons/tangling.py) on synthetic histories
whose crossings are known by construction."""
import numpy as np
import pandas as pd

from comparisons.tangling import LINE_PROBES, PRESENT_RATE, crossing_rate_over, verdict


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


def test_verdict_follows_the_declared_rule():
    full = 50.0
    # Mesh tangles at every mesh, about equally: physical.
    word, _ = verdict([(1, 2.0, full), (2, 2.0, full)], [(0.02, 1.0, full), (0.01, 0.9, full)])
    assert word == "physical"
    # Mesh clean, SPH rate halves and more with resolution: numerical.
    word, _ = verdict([(1, 2.0, full), (2, 0.8, full)], [(0.02, 0.0, full), (0.01, 0.0, full)])
    assert word == "numerical"
    # Mesh clean and SPH clean: neither rule, undecided.
    word, _ = verdict([(1, 0.0, full), (2, 0.0, full)], [(0.02, 0.0, full)])
    assert word == "undecided"
    # Too little coverage: undecided, whatever the rates.
    word, reason = verdict([(1, 2.0, full), (2, 2.0, 5.0)], [(0.01, PRESENT_RATE * 2, full)])
    assert word == "undecided" and "cover" in reason

"""Crossings of neighbouring v_r lines (comparisons/analyses/tangling.py) on synthetic histories
whose crossings are known by construction."""

import numpy as np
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

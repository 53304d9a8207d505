"""Crossings of neighbouring radial-velocity lines (paper §4.2, Fig. 7).

`crossing_rate_over` counts the raw sign changes of neighbouring bottom-probe v_r lines (p2,
p8, p21, p39, p63, ordered by initial radius; p1 sits on the axis) in one run: data for the
report, which decides nothing (noise counts, and the count depends on the time step).
`crossings_beyond` counts those beyond a band, as the disorder measure does
(comparisons/analyses/disorder.py); the verdict is comparisons/analyses/open_question.py's.
"""
from __future__ import annotations

import numpy as np

from ..vv.metrics import line_crossings

WINDOW = (10.0, 60.0)
LINE_PROBES = ("p2", "p8", "p21", "p39", "p63")


def _in_window(history, window):
    """(the history's times, which of them lie inside `window`)."""
    t = history["t"].to_numpy()
    return t, (t >= window[0]) & (t <= window[1])


def crossing_rate_over(history, window=WINDOW):
    """(crossings per µs, µs covered) of neighbouring v_r lines inside `window`; (None, 0)
    when the run does not reach it."""
    t, keep = _in_window(history, window)
    if keep.sum() < 3:
        return None, 0.0
    lines = [history[f"{p}.vr"].to_numpy()[keep] for p in LINE_PROBES if f"{p}.vr" in history]
    covered = float(t[keep][-1] - t[keep][0])
    if covered <= 0.0:
        return None, 0.0
    return len(line_crossings(t[keep], lines)) / covered, covered


def crossings_beyond(t, a, b, band):
    """Times at which line a − b changes sign by more than `band` each way (a Schmitt trigger:
    the difference must go from ≥ +band to ≤ −band, or back), so that a wobble inside the band,
    whatever the sampling, is no crossing. Each is placed where a − b passes zero last before
    it clears the band. `band` 0 counts every sign change."""
    d = np.asarray(a, float) - np.asarray(b, float)
    t = np.asarray(t, float)
    times, state, zero_at = [], 0, None
    for k in range(len(d)):
        if k and (d[k - 1] > 0) != (d[k] > 0):
            zero_at = t[k - 1] + (t[k] - t[k - 1]) * d[k - 1] / (d[k - 1] - d[k]) if d[k - 1] != d[k] else t[k]
        side = 1 if d[k] > band else (-1 if d[k] < -band else 0)
        if side and side != state:
            if state and zero_at is not None:
                times.append(zero_at)
            state = side
    return np.asarray(times)

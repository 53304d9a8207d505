"""The paper's three flow phases read off an SPH run's radial-velocity lines (paper §4.2).

Declared definitions (the paper gives only the words):
- end of impact: the first time from which every bottom probe's radial velocity stays
  within STEADY_BAND of its own mean over the next STEADY_SPAN µs (the lines are steady);
- tangling: neighbouring probes' lines (ordered by radius) cross; its rate is counted in
  bins of BIN µs, and a bin with at least TANGLED_RATE crossings per µs is "tangled";
- start of tangling: the start of the first tangled bin after the impact;
- new steady flow: the end of the last tangled bin, when an untangled bin follows it.
"""
from __future__ import annotations

import numpy as np

from ..vv.metrics import crossing_rate

BOTTOM_PROBES = ("p1", "p2", "p8", "p21", "p39", "p63")
PAPER_BOUNDARIES = (0.7, 10.0, 60.0)
STEADY_BAND = 0.2
STEADY_SPAN = 2.0
BIN = 2.0
TANGLED_RATE = 0.5


def find_phases(history):
    """(boundaries, centres, rate): boundaries = (end of impact, start of tangling,
    start of new steady flow), each a time in µs or None when not found."""
    t = history["t"].to_numpy()
    lines = [history[f"{p}.vr"].to_numpy() for p in BOTTOM_PROBES if f"{p}.vr" in history]
    end_impact = None
    for k, tk in enumerate(t):
        ahead = (t >= tk) & (t <= tk + STEADY_SPAN)
        if t[-1] < tk + STEADY_SPAN:
            break
        steady = True
        for v in lines[1:]:  # p1 sits on the axis, where v_r = 0 by symmetry
            mean = v[ahead].mean()
            if abs(mean) < 1e-12 or np.abs(v[ahead] - mean).max() > STEADY_BAND * abs(mean):
                steady = False
                break
        if steady:
            end_impact = float(tk)
            break
    centres, rate = crossing_rate(t, lines[1:], BIN)
    start_tangle = new_steady = None
    if end_impact is not None:
        tangled = (rate >= TANGLED_RATE) & (centres - 0.5 * BIN >= end_impact)
        if tangled.any():
            first = int(np.argmax(tangled))
            last = int(len(tangled) - 1 - np.argmax(tangled[::-1]))
            start_tangle = float(centres[first] - 0.5 * BIN)
            if last + 1 < len(tangled):
                new_steady = float(centres[last] + 0.5 * BIN)
    return (end_impact, start_tangle, new_steady), centres, rate

"""Metrics between histories and the per-run verification values (design §6, §7).

All functions take plain arrays (t in µs) read from run records; a comparison is made on
the reference's time samples inside a declared window, the other history linearly
interpolated onto them.
"""
from __future__ import annotations

import math

import numpy as np


def on_common_times(t_ref, y_ref, t_other, y_other, window):
    """(t, y_ref, y_other) on the reference's samples within window ∩ both histories."""
    t_ref, y_ref = np.asarray(t_ref, float), np.asarray(y_ref, float)
    t_other, y_other = np.asarray(t_other, float), np.asarray(y_other, float)
    lo = max(window[0], t_ref[0], t_other[0])
    hi = min(window[1], t_ref[-1], t_other[-1])
    keep = (t_ref >= lo) & (t_ref <= hi)
    if keep.sum() < 3:
        raise ValueError(f"fewer than 3 common samples in [{window[0]}, {window[1]}] us")
    t = t_ref[keep]
    return t, y_ref[keep], np.interp(t, t_other, y_other)


def sprague_geers(t, measured, computed):
    """Sprague & Geers (2004) magnitude M, phase P and combined C of `computed` against
    `measured` (the reference): M = √(∫c²/∫m²) − 1, P = arccos(∫mc/√(∫m²∫c²))/π,
    C = √(M² + P²); 0 for identical histories."""
    mm = np.trapezoid(measured * measured, t)
    cc = np.trapezoid(computed * computed, t)
    mc = np.trapezoid(measured * computed, t)
    if mm <= 0 or cc <= 0:
        raise ValueError("a history is identically zero over the window")
    M = math.sqrt(cc / mm) - 1.0
    P = math.acos(max(-1.0, min(1.0, mc / math.sqrt(mm * cc)))) / math.pi
    return M, P, math.hypot(M, P)


def peak(t, y):
    """(time, value) of the largest |y|."""
    k = int(np.argmax(np.abs(y)))
    return float(t[k]), float(y[k])


def relative_peak_difference(t, measured, computed):
    return (peak(t, computed)[1] - peak(t, measured)[1]) / abs(peak(t, measured)[1])


def peak_time_difference(t, measured, computed):
    return peak(t, computed)[0] - peak(t, measured)[0]


def energy_error(t, total):
    """Largest |E(t)/E(0) − 1| of a run's total energy."""
    total = np.asarray(total, float)
    return float(np.abs(total / total[0] - 1.0).max())


def line_crossings(t, lines):
    """Times at which any two neighbouring lines (in the given order) cross: the
    "tangling" of neighbouring probes' velocity lines (paper Fig. 7)."""
    t = np.asarray(t, float)
    times = []
    for a, b in zip(lines[:-1], lines[1:]):
        d = np.asarray(a, float) - np.asarray(b, float)
        sign = np.sign(d)
        k = np.flatnonzero(sign[:-1] * sign[1:] < 0)
        times.extend(t[k] + (t[k + 1] - t[k]) * d[k] / (d[k] - d[k + 1]))
    return np.sort(np.asarray(times))


def crossing_rate(t, lines, bin_width):
    """Crossings per µs of neighbouring lines, in bins of `bin_width` µs: (centres, rate)."""
    crossings = line_crossings(t, lines)
    edges = np.arange(t[0], t[-1] + bin_width, bin_width)
    counts, _ = np.histogram(crossings, bins=edges)
    return 0.5 * (edges[:-1] + edges[1:]), counts / bin_width

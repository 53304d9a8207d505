"""Probe measurements shared by every solver check (SPEC §7 definitions, written once).

- plateau: the mean of the bottom-centre probe's pressure over t ∈ [0.2, 0.65]·R/C, before
  the edge release arrives;
- arrival at a probe at height z: the first time its pressure reaches half of its own
  maximum over [0, 2z/Us].
"""
from __future__ import annotations

import numpy as np

PLATEAU_WINDOW = (0.2, 0.65)   # in units of R/C (SPEC §7)


def plateau_window(radius: float, sound_speed: float) -> tuple[float, float]:
    release = radius / sound_speed
    return PLATEAU_WINDOW[0] * release, PLATEAU_WINDOW[1] * release


def plateau_pressure(t, p, radius: float, sound_speed: float) -> float:
    """Mean pressure of the bottom-centre probe over the plateau window (SPEC §7)."""
    t, p = np.asarray(t), np.asarray(p)
    t0, t1 = plateau_window(radius, sound_speed)
    inside = (t >= t0) & (t <= t1)
    if inside.sum() < 2:
        raise ValueError(f"history has {inside.sum()} samples in the plateau window [{t0:.4g}, {t1:.4g}] us")
    # Trapezoidal time mean, so an uneven time step does not weight samples unevenly.
    return float(np.trapezoid(p[inside], t[inside]) / (t[inside][-1] - t[inside][0]))


def arrival_time(t, p, z: float, shock_speed: float) -> float:
    """First time p reaches half its maximum over [0, 2z/Us] (SPEC §7)."""
    t, p = np.asarray(t), np.asarray(p)
    window = t <= 2.0 * z / shock_speed
    if window.sum() < 2:
        raise ValueError(f"history ends before 2z/Us = {2 * z / shock_speed:.4g} us")
    tw, pw = t[window], p[window]
    half = 0.5 * pw.max()
    k = int(np.argmax(pw >= half))
    if k == 0:
        return float(tw[0])
    # Linear interpolation between the samples that straddle the half-maximum.
    return float(tw[k - 1] + (half - pw[k - 1]) * (tw[k] - tw[k - 1]) / (pw[k] - pw[k - 1]))


def bottom_centre_probe(probes) -> str:
    """Name of the probe on the axis nearest the wall: the one the plateau is read at."""
    on_axis = [p for p in probes if p.r == 0.0]
    if not on_axis:
        raise ValueError("the case has no probe on the axis (r = 0); the plateau check needs one")
    return min(on_axis, key=lambda p: p.z).name

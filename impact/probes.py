"""Probe measurements shared by every solver check (design §7 definitions, written once).

- plateau: the mean of the bottom-centre probe's pressure over t ∈ [0.2, 0.65]·R/C, before
  the edge release arrives;
- arrival at a probe at height z: for the FEM, the first time its pressure reaches half of
  its own maximum over [0, 2z/Us] (`arrival_time`); for SPH, whose kernel smears the front
  to a fraction of the FEM's amplitude, the lag of best correlation with the FEM history
  over [0, 2z/Us], which does not depend on amplitude (`arrival_lag`).
"""
from __future__ import annotations

import numpy as np

PLATEAU_WINDOW = (0.2, 0.65)   # in units of R/C (design §7)


def plateau_window(radius: float, sound_speed: float) -> tuple[float, float]:
    release = radius / sound_speed
    return PLATEAU_WINDOW[0] * release, PLATEAU_WINDOW[1] * release


def plateau_pressure(t, p, radius: float, sound_speed: float) -> float:
    """Mean pressure of the bottom-centre probe over the plateau window (design §7)."""
    t, p = np.asarray(t), np.asarray(p)
    t0, t1 = plateau_window(radius, sound_speed)
    inside = (t >= t0) & (t <= t1)
    if inside.sum() < 2:
        raise ValueError(f"history has {inside.sum()} samples in the plateau window [{t0:.4g}, {t1:.4g}] us")
    # Trapezoidal time mean, so an uneven time step does not weight samples unevenly.
    return float(np.trapezoid(p[inside], t[inside]) / (t[inside][-1] - t[inside][0]))


def arrival_time(t, p, z: float, shock_speed: float) -> float:
    """First time p reaches half its maximum over [0, 2z/Us] (design §7)."""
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


# Samples of the uniform grid over the window [0, 2z/Us]; the lag search steps by one sample.
LAG_SAMPLES = 2000


def arrival_lag(t_ref, p_ref, t, p, z: float, shock_speed: float) -> tuple[float, float]:
    """Lag τ (µs) of best normalised cross-correlation of p(t + τ) with p_ref(t), and that
    correlation: the amplitude-independent SPH arrival of design §7.

    Over the window t ∈ [0, W], W = 2z/Us, both histories are resampled (linear
    interpolation) on a uniform grid of LAG_SAMPLES + 1 points; τ is searched over
    [−z/Us, +z/Us] in steps of W/LAG_SAMPLES and refined by the parabola through the best
    lag and its two neighbours. The correlation at a lag is the Pearson coefficient of the
    two windows (each less its mean, over the product of their norms), so scaling p by any
    positive factor leaves τ and the correlation unchanged; 1 means the same shape. A
    window without variation (a flat history) has no shape and correlates 0.

    A positive τ means p arrives later than p_ref. The shifted window [τ, W + τ] reads p
    beyond the reference window, so `t` must reach W + z/Us: a shorter history raises
    ValueError (the lag range is never shrunk, which could hide the true lag). Before its
    first sample at the contact time t = 0, p is held at that sample's value: before
    contact the body is unstressed and at rest relative to itself. A history that starts
    after t = 0, or a reference that does not cover [0, W], raises ValueError as well.
    """
    t_ref, p_ref = np.asarray(t_ref, dtype=float), np.asarray(p_ref, dtype=float)
    t, p = np.asarray(t, dtype=float), np.asarray(p, dtype=float)
    if z <= 0.0 or shock_speed <= 0.0:
        raise ValueError(f"arrival_lag needs z > 0 and Us > 0 (got z = {z!r}, Us = {shock_speed!r})")
    travel = z / shock_speed
    width = 2.0 * travel
    step = width / LAG_SAMPLES
    if len(t_ref) < 2 or t_ref[0] > 0.0 or t_ref[-1] < width * (1.0 - 1e-9):
        raise ValueError(f"reference history covers [{t_ref[0]:.4g}, {t_ref[-1]:.4g}] us, not the window "
                         f"[0, 2z/Us = {width:.4g}] us")
    if len(t) < 2 or t[0] > 1e-9 * width:
        raise ValueError(f"history starts at {t[0]:.4g} us, after the contact at t = 0")
    if t[-1] < (width + travel) * (1.0 - 1e-9):
        raise ValueError(f"history ends at {t[-1]:.4g} us, before 2z/Us + z/Us = {width + travel:.4g} us, "
                         f"the end of the latest shifted window")
    grid = np.arange(LAG_SAMPLES + 1) * step
    a = np.interp(grid, t_ref, p_ref)
    a -= a.mean()
    # p on the same grid from −z/Us to 2z/Us + z/Us: a lag of k steps is a slice. np.interp
    # holds the first value before t[0] = 0 (the state at contact).
    shifts = LAG_SAMPLES // 2
    b = np.interp(np.arange(-shifts, LAG_SAMPLES + shifts + 1) * step, t, p)
    windows = np.lib.stride_tricks.sliding_window_view(b, LAG_SAMPLES + 1)   # (2·shifts + 1, N)
    centred = windows - windows.mean(axis=1, keepdims=True)
    norms = np.linalg.norm(centred, axis=1) * np.linalg.norm(a)
    # Relative to the largest norm: a window whose variation is rounding noise has no shape.
    flat = norms <= 1e-12 * max(norms.max(), np.finfo(float).tiny)
    corr = np.where(flat, 0.0, centred @ a / np.where(flat, 1.0, norms))
    k = int(np.argmax(corr))
    offset, peak = 0.0, float(corr[k])
    if 0 < k < len(corr) - 1:
        c0, c1, c2 = corr[k - 1], corr[k], corr[k + 1]
        curvature = c0 - 2.0 * c1 + c2
        if curvature < 0.0:
            offset = 0.5 * (c0 - c2) / curvature
            peak = float(c1 - 0.25 * (c0 - c2) * offset)
    return float((k - shifts + offset) * step), min(peak, 1.0)


def bottom_centre_probe(probes) -> str:
    """Name of the probe on the axis nearest the wall: the one the plateau is read at."""
    on_axis = [p for p in probes if p.r == 0.0]
    if not on_axis:
        raise ValueError("the case has no probe on the axis (r = 0); the plateau check needs one")
    return min(on_axis, key=lambda p: p.z).name

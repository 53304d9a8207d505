"""The mesh reference's horizon t_ref (design §5, "The horizon"): the time up to which the ALE
meshes are a reference, and after which their numbers are samples.

t_ref is the first time at which any of these holds:
- the ensemble spread of p8 u_r on a mesh exceeds SPREAD_LIMIT of its ensemble mean (the
  spread is 2σ of the members, or their range below 5 members; the mean is its largest
  magnitude so far, and counts once it exceeds 100 times the members' initial spread, so that
  the perturbation put in is not taken for its growth), on any mesh with an ensemble;
- the ensemble mean detached mass exceeds DETACHED_LIMIT of the body's mass on any mesh;
- the mesh sequence of p8 u_r (ensemble means, coarsest to finest), from the end of the impact
  phase on, stops being monotone (two successive differences of opposite sign, each beyond the
  members' spread on its meshes and beyond SPREAD_LIMIT of the value, the precision the
  reference is held to), or
  can no longer be judged because fewer than three meshes reach the time: a sequence that
  cannot be checked is not a reference.
Read from records only; histories are compared on common samples every SAMPLE_DT µs.
"""
from __future__ import annotations

import numpy as np

SPREAD_LIMIT = 0.01
DETACHED_LIMIT = 0.01
SAMPLE_DT = 0.05
RANGE_BELOW = 5          # members: below this the spread is the range, else 2σ


def spread_of(values) -> tuple[float, float]:
    """(mean, spread) of one ensemble's values: 2σ, or the range below RANGE_BELOW members;
    NaN spread for one member."""
    v = np.asarray(values, dtype=float)
    if len(v) < 2:
        return float(v.mean()), float("nan")
    return float(v.mean()), float(2.0 * v.std(ddof=1) if len(v) >= RANGE_BELOW else np.ptp(v))


def ensemble_spread(histories, column, t):
    """(mean, spread) of `column` over the members on times `t` (linear interpolation; each
    member counts only up to its own end: NaN beyond)."""
    values = np.array([np.where(t <= h["t"].iloc[-1], np.interp(t, h["t"], h[column]), np.nan) for h in histories])
    n = np.sum(~np.isnan(values), axis=0)
    mean, spread = np.full(t.shape, np.nan), np.full(t.shape, np.nan)
    some, two = n >= 1, n >= 2
    mean[some] = np.nanmean(values[:, some], axis=0)
    if len(histories) < RANGE_BELOW:
        spread[two] = np.nanmax(values[:, two], axis=0) - np.nanmin(values[:, two], axis=0)
    else:
        spread[two] = 2.0 * np.nanstd(values[:, two], axis=0, ddof=1)
    return mean, spread


def reference_horizon(meshes, t_max=90.0, column="p8.ur", judged_from=None):
    """(t_ref, reason, per-mesh rows) of `meshes`: [(element size, [member histories])], any
    order. A mesh with one member has no spread and adds only its mean to the sequence. The
    sequence is judged from `judged_from` on, by default the end of the impact phase on the
    finest mesh (comparisons/analyses/phases.py): before it the front is passing the probe, and the
    meshes' order there is the front's timing, which the 0–10.95 µs gates judge."""
    meshes = sorted(meshes, key=lambda m: -m[0])          # coarsest first
    if judged_from is None:
        from .phases import find_phases

        judged_from = find_phases(meshes[-1][1][0])[0][0] or 0.0
    t = np.arange(0.0, t_max + 0.5 * SAMPLE_DT, SAMPLE_DT)
    means, spreads, detached = [], [], []
    for _, hs in meshes:
        mean, spread = ensemble_spread(hs, column, t)
        means.append(mean)
        spreads.append(spread)
        detached.append(ensemble_spread(hs, "shape.detached_mass", t)[0])
    events = []
    for (size, hs), mean, s, d in zip(meshes, means, spreads, detached):
        if len(hs) >= 2:
            # Relative to the largest |mean| reached so far, and only once that is beyond
            # 1/SPREAD_LIMIT times the members' initial spread: before, the 1 % would measure
            # the perturbation put in (u_r is 0 until the shock reaches the probe), not its growth.
            scale = np.fmax.accumulate(np.abs(np.nan_to_num(mean)))
            initial = float(np.nan_to_num(s)[0])
            over = np.flatnonzero((scale > initial / SPREAD_LIMIT) & (s > SPREAD_LIMIT * scale))
            if over.size:
                k = over[0]
                events.append((t[k], f"the spread of {column} over the {len(hs)} members on {size:g} cm "
                                     f"exceeds {SPREAD_LIMIT:.0%} of their mean ({s[k] / scale[k]:.2%})"))
        over = np.flatnonzero(d > DETACHED_LIMIT)
        if over.size:
            events.append((t[over[0]], f"the detached mass on {size:g} cm exceeds {DETACHED_LIMIT:.0%}"))
    # The mesh sequence: reversed where two successive differences have opposite signs and
    # each is larger than the members' spread on its two meshes (a difference inside the
    # ensemble's own scatter orders nothing).
    # A difference below SPREAD_LIMIT of the value is a tie too: the reference is trusted to
    # that precision, so an order finer than it is not judged.
    noise = [np.fmax(np.nan_to_num(s, nan=0.0), SPREAD_LIMIT * np.abs(np.nan_to_num(m))) for s, m in zip(spreads, means)]
    for k, tk in enumerate(t):
        if tk < judged_from:
            continue
        here = [(m[k], n[k]) for m, n in zip(means, noise) if not np.isnan(m[k])]
        if len(here) < 3:
            events.append((tk, f"only {len(here)} mesh(es) reach {tk:g} µs: the sequence cannot be judged"))
            break
        values = [v for v, _ in here]
        steps = [(b[0] - a[0], max(a[1], b[1])) for a, b in zip(here, here[1:])]
        if any(d1 * d2 < 0 and abs(d1) > n1 and abs(d2) > n2 for (d1, n1), (d2, n2) in zip(steps, steps[1:])):
            events.append((tk, f"the mesh sequence of {column} stops being monotone ("
                               + ", ".join(f"{v:.5g}" for v in values) + ", coarsest first)"))
            break
    if not events:
        return t_max, f"no condition met to {t_max:g} µs", meshes
    t_ref, reason = min(events, key=lambda e: e[0])
    return float(t_ref), reason, meshes

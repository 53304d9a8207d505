"""The mesh reference's horizon t_ref (design §5, "The horizon"): the time up to which the ALE
meshes are a reference, and after which their numbers are samples.

t_ref is the first time at which any of these holds:
- the ensemble spread of p8 u_r on a mesh exceeds SPREAD_LIMIT of its ensemble mean (the
  spread is 2σ of the members, or their range below 5 members), on any mesh with an ensemble;
- the ensemble mean detached mass exceeds DETACHED_LIMIT of the body's mass on any mesh;
- the mesh sequence of p8 u_r (ensemble means, coarsest to finest) stops being monotone (two
  successive differences of opposite sign, each beyond the members' spread on its meshes), or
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


def reference_horizon(meshes, t_max=90.0, column="p8.ur"):
    """(t_ref, reason, per-mesh rows) of `meshes`: [(element size, [member histories])], any
    order. A mesh with one member has no spread and adds only its mean to the sequence."""
    meshes = sorted(meshes, key=lambda m: -m[0])          # coarsest first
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
            over = np.flatnonzero(s > SPREAD_LIMIT * np.abs(mean))
            if over.size:
                k = over[0]
                events.append((t[k], f"the spread of {column} over the {len(hs)} members on {size:g} cm "
                                     f"exceeds {SPREAD_LIMIT:.0%} of their mean ({s[k] / abs(mean[k]):.2%})"))
        over = np.flatnonzero(d > DETACHED_LIMIT)
        if over.size:
            events.append((t[over[0]], f"the detached mass on {size:g} cm exceeds {DETACHED_LIMIT:.0%}"))
    # The mesh sequence: reversed where two successive differences have opposite signs and
    # each is larger than the members' spread on its two meshes (a difference inside the
    # ensemble's own scatter orders nothing).
    noise = [np.nan_to_num(s, nan=0.0) for s in spreads]
    for k, tk in enumerate(t):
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

"""The paper's open question, asked of data: is the tangling of neighbouring radial-velocity
lines over 10–60 µs (paper §4.2, Fig. 7) physical, or an SPH error?

The measure: crossings per µs of neighbouring bottom-probe v_r lines (p2, p8, p21, p39, p63,
ordered by initial radius; p1 sits on the axis) over the window, in every run that covers
it, SPH at each resolution and the ALE mesh reference at each mesh. A run that stops inside
the window is measured over the part it covers, and says so.

The verdict rule, declared before the numbers (PRESENT_RATE is `phases.TANGLED_RATE`):
- **physical** when the finest mesh shows the tangling (rate ≥ PRESENT_RATE) and it
  survives refinement (the finest mesh's rate ≥ SURVIVES × the coarsest's);
- **numerical** when the finest mesh does not show it (rate < PRESENT_RATE) and the SPH's
  coarsest resolution does, with a rate that falls with resolution (the finest resolution's
  ≤ FADES × the coarsest's), or the SPH shows it at every resolution while the mesh does not;
- **undecided** otherwise, or when fewer than two levels of either method cover ≥ MIN_COVER
  of the window.
"""
from __future__ import annotations

import numpy as np

from .metrics import line_crossings
from .phases import TANGLED_RATE

WINDOW = (10.0, 60.0)
LINE_PROBES = ("p2", "p8", "p21", "p39", "p63")
PRESENT_RATE = TANGLED_RATE
SURVIVES = 0.5
FADES = 0.5
MIN_COVER = 0.5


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


def verdict(sph_rates, fem_rates, window=WINDOW):
    """The rule of the module docstring. sph_rates: [(resolution, rate, covered)] coarsest
    first; fem_rates: [(spacing, rate, covered)] coarsest first. Returns (word, reason)."""
    span = window[1] - window[0]
    sph = [(k, r) for k, r, c in sph_rates if r is not None and c >= MIN_COVER * span]
    fem = [(k, r) for k, r, c in fem_rates if r is not None and c >= MIN_COVER * span]
    if len(fem) < 1 or len(sph) < 2:
        return "undecided", (f"{len(sph)} SPH resolution(s) and {len(fem)} mesh(es) cover at least "
                             f"{MIN_COVER:.0%} of {window[0]:g}–{window[1]:g} µs; the rule needs two and one")
    fem_finest, fem_coarsest = fem[-1][1], fem[0][1]
    sph_finest, sph_coarsest = sph[-1][1], sph[0][1]
    if fem_finest >= PRESENT_RATE and (len(fem) < 2 or fem_finest >= SURVIVES * fem_coarsest):
        if len(fem) < 2:
            return "undecided", (f"the mesh shows {fem_finest:.2f} crossings/µs, but only one mesh covers the "
                                 "window, so survival under refinement is not measured")
        return "physical", (f"the finest mesh shows {fem_finest:.2f} crossings/µs (≥ {PRESENT_RATE:g}) and keeps "
                            f"{fem_finest / fem_coarsest:.0%} of the coarsest mesh's rate under refinement")
    if fem_finest < PRESENT_RATE:
        if sph_coarsest >= PRESENT_RATE and sph_finest <= FADES * sph_coarsest:
            return "numerical", (f"the finest mesh shows {fem_finest:.2f} crossings/µs (< {PRESENT_RATE:g}) and "
                                 f"the SPH rate falls from {sph_coarsest:.2f} to {sph_finest:.2f} with resolution")
        if all(r >= PRESENT_RATE for _, r in sph):
            return "numerical", (f"every SPH resolution shows ≥ {PRESENT_RATE:g} crossings/µs while the finest mesh "
                                 f"shows {fem_finest:.2f}")
    return "undecided", (f"mesh {fem_coarsest:.2f} → {fem_finest:.2f}, SPH {sph_coarsest:.2f} → {sph_finest:.2f} "
                         "crossings/µs (coarsest → finest) fit neither rule")


# The observables of the open question on ensembles (design §6 "Ensembles"): the ring-mean v_r
# of every bottom ring at its material point, the order of the rings by their v_r, and the
# crossings of neighbouring lines that clear the ensemble's own spread.
HYSTERESIS_SIGMAS = 3.0


def ring_lines(history, window=WINDOW):
    """(t, [ring-mean v_r of each LINE_PROBES ring, in the order of their initial radii]) inside
    `window`: the axisymmetric field at the rings' material points (in r–z the point's value)."""
    t, keep = _in_window(history, window)
    return t[keep], [history[f"{p}.ring.vr"].to_numpy()[keep] for p in LINE_PROBES]


def order_index(lines):
    """Kendall's τ between the rings' order by initial radius (LINE_PROBES is ordered) and their
    v_r, at every sample: 1 when v_r grows with the radius, −1 when the order is reversed. Ties
    count half (τ-a): equal speeds are neither order."""
    v = np.asarray(lines, dtype=float)          # (rings, samples)
    n = v.shape[0]
    pairs = n * (n - 1) / 2
    score = np.zeros(v.shape[1])
    for i in range(n):
        for j in range(i + 1, n):
            score += np.sign(v[j] - v[i])
    return score / pairs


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


def ensemble_band(members_lines):
    """HYSTERESIS_SIGMAS × the ensemble's standard deviation of each neighbouring difference,
    as the root mean square over the samples: [(ring i, ring i+1) band]. `members_lines` is one
    `ring_lines` list per member, on common samples. Needs two members or more."""
    v = np.asarray(members_lines, dtype=float)   # (members, rings, samples)
    if v.shape[0] < 2:
        raise ValueError(f"an ensemble band needs two members or more, not {v.shape[0]}")
    diff = v[:, :-1, :] - v[:, 1:, :]
    return HYSTERESIS_SIGMAS * np.sqrt(diff.var(axis=0, ddof=1).mean(axis=1))

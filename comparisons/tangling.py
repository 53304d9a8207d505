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

from .metrics import line_crossings
from .phases import TANGLED_RATE

WINDOW = (10.0, 60.0)
LINE_PROBES = ("p2", "p8", "p21", "p39", "p63")
PRESENT_RATE = TANGLED_RATE
SURVIVES = 0.5
FADES = 0.5
MIN_COVER = 0.5


def crossing_rate_over(history, window=WINDOW):
    """(crossings per µs, µs covered) of neighbouring v_r lines inside `window`; (None, 0)
    when the run does not reach it."""
    t = history["t"].to_numpy()
    keep = (t >= window[0]) & (t <= window[1])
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

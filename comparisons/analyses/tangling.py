"""The paper's open question, asked of data: is the tangling of neighbouring radial-velocity
lines over 10–60 µs (paper §4.2, Fig. 7) physical, or an SPH error?

`crossing_rate_over` counts the raw sign changes of neighbouring bottom-probe v_r lines (p2,
p8, p21, p39, p63, ordered by initial radius; p1 sits on the axis) in one run: data for the
report, which decides nothing (noise counts, and the count depends on the time step). The
decision is the rule below, on ensembles (`decide_open_question`).
"""
from __future__ import annotations

import numpy as np

from ..vv.metrics import line_crossings

WINDOW = (10.0, 60.0)
LINE_PROBES = ("p2", "p8", "p21", "p39", "p63")
MIN_COVER = 0.5          # of the window, for an estimate to count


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


# The open question decided on ensembles: the rule, declared before the tangling study's runs
# (design §6, "The open question"). The observable of a run family at one level is the rate of
# crossings of neighbouring ring-mean v_r lines that clear the ensemble's band, per µs of the
# window, with the 95 % confidence interval of its ensemble mean; "ordered" is a rate of 0.
# - **physical**: the default SPH family shows it at its finest level (mean > DECISIVE ×
#   its interval U), it has converged there (three levels or more, the last change below U,
#   the changes shrinking), it moves by less than U with every dissipation option and kernel,
#   and no mesh that covers the window contradicts it (a mesh within DECISIVE × U of 0);
# - **numerical**: it falls with resolution (the finest level below the coarsest by more
#   than DECISIVE × their combined interval), or an option moves it by more than DECISIVE × U;
# - **artefact of the printed scheme**: only `sph.formulation = "paper_as_printed"` shows it:
#   the printed scheme's rate > DECISIVE × its U, and every corrected family at every level
#   within DECISIVE × U of ordered;
# - **ordered**: no family shows it (every level within DECISIVE × U of 0, the printed scheme
#   included): the flow the corrected and the printed schemes compute is ordered, to the
#   power of the test (a rate of DECISIVE × U could not have been missed);
# - **undecided** otherwise, or when a level has fewer than MIN_MEMBERS members or covers less
#   than MIN_COVER of the window; never counted as a decision.
# U at a level is the root-sum-square of the ensemble mean's 95 % interval and, at the finest
# level, the last change with resolution (the level's own discretisation uncertainty).
# Amended after the first runs, and disclosed as such (design §6): a crossing count that every
# member shares has a zero interval, which made U = 0 and the test's power 0. So the interval
# is taken as at least the count's resolution, one crossing over the window covered
# (Estimate.u), and every level of a family with a coarser level (the 3D SPH's too, not only
# the default's finest) carries its change from that level. Both raise U only, so they can
# take a "shows" away but never make one.
DECISIVE = 3.0
MIN_MEMBERS = 2
SAMPLES = 501      # the common times on which the members' lines are compared


def common_lines(histories, window=WINDOW):
    """(t, [member: [ring-mean v_r of each ring]]) on SAMPLES common times over the part of
    `window` every member covers (each member's history interpolated linearly)."""
    ends = [float(h["t"].iloc[-1]) for h in histories]
    t_end = min(min(ends), window[1])
    if t_end <= window[0]:
        return np.zeros(0), []
    t = np.linspace(window[0], t_end, SAMPLES)
    # The axisymmetric FEM's ring mean is its point's value (it records no ring columns).
    members = [[np.interp(t, h["t"].to_numpy(), h[f"{p}.ring.vr" if f"{p}.ring.vr" in h else f"{p}.vr"].to_numpy())
                for p in LINE_PROBES] for h in histories]
    return t, members


def _usable(members, covered, window):
    """Whether an estimate counts for the rule: MIN_MEMBERS or more, MIN_COVER of the window."""
    return members >= MIN_MEMBERS and covered >= MIN_COVER * (window[1] - window[0])


class Estimate:
    """An ensemble's estimate of one observable at one level: its mean, the 95 % interval of
    the mean (Student's t over the members), the members and the µs of the window covered."""

    def __init__(self, values, covered, window=WINDOW, floor=0.0):
        from scipy.stats import t as student

        self.values = np.asarray(values, dtype=float)
        self.n = len(self.values)
        self.mean = float(self.values.mean()) if self.n else float("nan")
        self.ci = (float(student.ppf(0.975, self.n - 1) * self.values.std(ddof=1) / np.sqrt(self.n))
                   if self.n >= 2 else float("inf"))
        self.covered, self.window = covered, tuple(window)
        self.usable = _usable(self.n, covered, window)
        # The uncertainty the rule reads: the interval, at least the observable's resolution
        # (`floor`; for a crossing count, one crossing over the window covered).
        self.u = max(self.ci, floor)

    @classmethod
    def from_summary(cls, n, mean, ci, u, covered, window=WINDOW):
        """The Estimate a result file keeps of an ensemble (comparisons/analyses/open_question.py): its
        members, mean, interval, U and µs covered, without the members' values."""
        e = cls([], covered, window)
        e.values, e.n, e.mean, e.ci, e.u = None, int(n), float(mean), float(ci), float(u)
        e.usable = _usable(e.n, covered, window)
        return e

    def __repr__(self):
        return (f"{self.mean:.3g} ± {self.ci:.2g}" + (f" (U {self.u:.2g})" if self.u > self.ci else "")
                + f" ({self.n} members, {self.covered:.3g} µs)")


def ensemble_observables(histories, window=WINDOW):
    """(crossing-rate Estimate, disorder Estimate) of one level's members: crossings per µs of
    neighbouring ring lines beyond the ensemble's HYSTERESIS_SIGMAS band, and the mean
    disorder (1 − τ)/2 over the window (0 ordered, 1 reversed)."""
    t, members = common_lines(histories, window)
    covered = float(t[-1] - t[0]) if len(t) else 0.0
    if len(members) < 2 or covered <= 0.0:
        return Estimate([], covered, window), Estimate([], covered, window)
    band = ensemble_band(members)
    rates, disorder = [], []
    for lines in members:
        n = sum(len(crossings_beyond(t, lines[i], lines[i + 1], band[i])) for i in range(len(lines) - 1))
        rates.append(n / covered)
        disorder.append(float(np.mean((1.0 - order_index(lines)) / 2.0)))
    return Estimate(rates, covered, window, floor=1.0 / covered), Estimate(disorder, covered, window)


def _shows(e: Estimate, u: float) -> bool:
    return e.mean > DECISIVE * u


def _level_uncertainties(levels):
    """U of each level of one family, [(resolution, Estimate)] coarsest first: its Estimate.u,
    and from the second level on its change from the level before in root-sum-square."""
    return [float(np.hypot(e.u, e.mean - levels[i - 1][1].mean)) if i else e.u for i, (_, e) in enumerate(levels)]


def _families(named):
    """[(label, Estimate)] named `<family>_res<k>` (others without a resolution are a family of
    one) as [[(k, Estimate)] of each family's usable levels, coarsest first]."""
    out = {}
    for label, e in named:
        if not e.usable:
            continue
        family, _, k = label.rpartition("_res")
        key, k = (family, int(k)) if family and k.isdigit() else (label, 1)
        out.setdefault(key, []).append((k, e))
    return [sorted(levels, key=lambda x: x[0]) for levels in out.values()]


def decide_open_question(levels, options=(), printed=None, meshes=(), others=()):
    """The rule above. levels: [(resolution, Estimate)] of the default SPH family, coarsest
    first; options: [(name, Estimate)] of other dissipation options and kernels at the level
    of `levels` whose resolution they name as `name@resolution`; printed: (label, Estimate)
    of the printed scheme or None; meshes: [(label, Estimate)] of the mesh reference over the
    window before its horizon; others: [(label, Estimate)] of other corrected families (the
    3D SPH), which count in whether any corrected run shows it. Returns (verdict, interval,
    power, reasons): the finest level's estimate as (mean, U), and the smallest rate the test
    could not miss."""
    reasons = []
    usable = [(k, e) for k, e in levels if e.usable]
    if len(usable) < 2 or len(usable) < len(levels):
        short = [f"resolution {k}: {e!r}" for k, e in levels if not e.usable]
        return "undecided", None, None, [f"the default family needs two usable levels or more "
                                          f"(≥ {MIN_MEMBERS} members, ≥ {MIN_COVER:.0%} of the window); "
                                          f"not usable: {', '.join(short) or 'fewer than two levels'}"]
    (k_c, coarse), (_, prev), (k_f, fine) = usable[0], usable[-2], usable[-1]
    change = fine.mean - prev.mean
    u = float(np.hypot(fine.u, change))
    power = DECISIVE * u
    interval = (fine.mean, u)
    reasons.append(f"finest level (resolution {k_f}): {fine!r}; U = √(interval² + last change²) = {u:.3g}")
    opts = [(name, e) for name, e in options if e.usable]
    at = {k: e for k, e in usable}
    moved = []
    for name, e in opts:
        ref = at.get(int(name.rsplit("@", 1)[1])) if "@" in name else fine
        if ref is None:
            continue
        moved.append((name, abs(e.mean - ref.mean), float(np.hypot(e.u, ref.u))))
    falls = coarse.mean - fine.mean > DECISIVE * float(np.hypot(coarse.u, fine.u))
    sensitive = [m for m in moved if m[1] > DECISIVE * max(m[2], u)]
    if falls or sensitive:
        if falls:
            reasons.append(f"it falls with resolution: {coarse.mean:.3g} at {k_c} → {fine.mean:.3g} at {k_f}")
        for name, d, _ in sensitive:
            reasons.append(f"{name} moves it by {d:.3g} (> {DECISIVE:g} × U)")
        return "numerical", interval, power, reasons
    shown_anywhere = any(_shows(e, max(level_u, u if k == k_f else level_u))
                         for (k, e), level_u in zip(usable, _level_uncertainties(usable))) or \
        any(_shows(e, e.u) for _, e in opts) or \
        any(_shows(e, level_u) for family in _families(others) for (_, e), level_u in
            zip(family, _level_uncertainties(family)))
    printed_shows = printed is not None and printed[1].usable and _shows(printed[1], printed[1].u)
    if _shows(fine, u):
        diffs = [abs(b.mean - a.mean) for (_, a), (_, b) in zip(usable, usable[1:])]
        converged = len(usable) >= 3 and abs(change) < u and diffs[-1] <= diffs[-2]
        # No option run is no evidence of insensitivity (missing evidence never passes).
        insensitive = bool(moved) and all(d < max(ci, u) for _, d, ci in moved)
        contradicted = [label for label, e in meshes if e.usable and not _shows(e, max(e.u, u))]
        if converged and insensitive and not contradicted:
            reasons.append("converged in resolution, insensitive to every option, no mesh contradicts it")
            return "physical", interval, power, reasons
        if not converged:
            reasons.append(f"shown at the finest level but not converged (changes {', '.join(f'{d:.3g}' for d in diffs)})")
        if not moved:
            reasons.append("no dissipation option or kernel was run at a level of the family, so its "
                           "insensitivity to them is not shown")
        elif not insensitive:
            reasons.append("an option moves it by more than U")
        if contradicted:
            reasons.append(f"the mesh ({', '.join(contradicted)}) is within {DECISIVE:g} × U of ordered")
        return "undecided", interval, power, reasons
    if printed_shows and not shown_anywhere:
        reasons.append(f"only the printed scheme shows it: {printed[0]}: {printed[1]!r}")
        return "artefact of the printed scheme", interval, power, reasons
    if not shown_anywhere:
        reasons.append(f"no corrected family shows a rate above {DECISIVE:g} × its U")
        if printed is None:
            reasons.append("the printed scheme was not run, so the paper's tangling is not explained")
            return "undecided", interval, power, reasons
        if not printed[1].usable:
            reasons.append(f"the printed scheme's runs cannot be read over the window ({printed[0]}: {printed[1]!r}), "
                           "so the paper's tangling is not explained")
            return "undecided", interval, power, reasons
        reasons.append("nor does the printed scheme")
        return "ordered", interval, power, reasons
    reasons.append("shown by some family or level but not by the default's finest")
    return "undecided", interval, power, reasons

"""The paper's open question measured (design §6, "The open question: disorder and its power"):
a continuous disorder measure of the radial-velocity lines, its uncertainty, and the power of
the test that reads it, from records only.

The lines are v_r histories ordered by initial radius, in four sets (LINE_SETS). Three follow
the paper's Fig. 7 particles, 1, 2, 8, 21, 39 and 63 of the 1472-particle layout (PAPER_LINES):
- `particles`: the particle nearest each material point at t = 0, followed as itself
  (`<probe>.particle.vr`; the mesh's tracer there, `<probe>.vr`, in a mesh record);
- `tracers`: a passive tracer at the material point (`<probe>.vr`), the kernel interpolate;
- `ring means`: the ring mean of the tracers around the axis (`<probe>.ring.vr`; in r–z and on
  the mesh the point's value, so there it is the tracers' set and is not judged again).
The fourth, `layer`, is the record's whole bottom layer (impact/contract.py LAYER_QUANTITIES:
the SPH's lowest particles, one per ring; the mesh's tracers at its lowest elements' centres),
`<name>.vr` for the summary's `layer` names. Its line count grows with resolution, and D then
tends to the total decrease of v_r along the layer (the sum over inverted pairs telescopes),
so its levels converge to a quantity of the flow, not of the line count.

D(t) = Σ_i max(0, v_i − v_{i+1}) / u0 over neighbouring lines: 0 while each line is slower
than the next one out, the order of a spreading flow; each inverted pair adds its inversion.
Noise reorders nearly equal lines, so it is measured, not assumed away: each neighbouring
difference δ_i = v_{i+1} − v_i is split into its part slower than `smoothing` µs (a centred
moving mean) and the rest, whose rms σ_i is the lines' noise. Noise alone of that size would
make E[max(0, −δ − ε)] − max(0, −δ) of disorder (ε ~ N(0, σ²)): `noise_floor`. The excess
X = D − floor is the disorder the noise does not explain; it is what the rule reads.

Per window (tolerances.toml [open_question]): the time means D̄ and X̄, the crossings (sign
changes of δ_i beyond `band_sigmas`·σ_i, a Schmitt trigger: comparisons/analyses/tangling.py
crossings_beyond) and the raw sign changes; X̄'s 95 % interval over time by a moving-block
bootstrap whose block is at least twice the integrated autocorrelation time of X(t).

    jetbench tangling RUN [RUN ...] [--json FILE]      (comparisons/tangling.py)
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.special import ndtr

from .tangling import crossings_beyond

PAPER_LINES = ("p1", "p2", "p8", "p21", "p39", "p63")
# Each set's column infix in an SPH record: `<name>.<infix><q>` (a mesh record: `<name>.<q>`).
LINE_SETS = {"particles": "particle.", "tracers": "", "ring means": "ring.", "layer": ""}
SAMPLE_DT = 0.01          # µs: the common grid the lines are compared on


def declarations(tolerances) -> dict:
    """tolerances.toml [open_question], with its windows as [(id, start, end)]."""
    table = dict(tolerances["open_question"])
    table["windows"] = [(w["id"], float(w["start"]), float(w["end"])) for w in table["window"]]
    return table


def velocity_scale(summary) -> float:
    """u0 of the record's case (cm/µs)."""
    return float(summary["resolved_case"]["values"]["impact.velocity"])


def line_names(summary, line_set: str) -> list:
    """The set's lines in order of initial radius: the paper's probes, or the record's bottom
    layer (KeyError for a record written before the layer, naming it)."""
    if line_set != "layer":
        return list(PAPER_LINES)
    names = (summary.get("layer") or {}).get("names")
    if not names:
        raise KeyError("the record has no bottom layer (`layer` in its summary): a record written before the layer "
                       "lines must be run again for the `layer` set")
    return list(names)


def line_column(summary, line_set: str, name: str, quantity: str = "vr") -> str:
    return f"{name}.{quantity}" if is_mesh(summary) else f"{name}.{LINE_SETS[line_set]}{quantity}"


def line_radii0(summary, line_set: str):
    """Each line's initial radius: the probe's particle's for `particles`, the layer's own."""
    if line_set == "layer":
        return np.asarray(summary["layer"]["r0"], dtype=float)
    info = [summary["probes"][p] for p in PAPER_LINES]
    key = "particle_r0" if line_set == "particles" and not is_mesh(summary) else "r0"
    return np.array([i.get(key, i["r0"]) for i in info], dtype=float)


def lines_of(history, summary, line_set: str, quantity: str = "vr"):
    """(t, V) on the SAMPLE_DT grid over the record: V (lines, samples), ordered by initial
    radius. A mesh record has no particle or ring columns: its tracer's value stands for both.
    An SPH record without them is older than the particle columns: KeyError naming one."""
    t_rec = history["t"].to_numpy()
    t = np.arange(t_rec[0], t_rec[-1] + 1e-12, SAMPLE_DT)
    columns = [line_column(summary, line_set, p, quantity) for p in line_names(summary, line_set)]
    missing = [c for c in columns if c not in history]
    if missing:
        raise KeyError(f"the record has no column {missing[0]!r} (the {line_set} lines; an SPH record "
                       f"written before the particle columns must be run again)")
    return t, np.array([np.interp(t, t_rec, history[c].to_numpy()) for c in columns])


def judged_sets(summaries) -> list:
    """The line sets that differ on these records: `ring means` only where some record is 3D
    (in r–z and on the mesh it is the tracers' set), `layer` only where every record has it."""
    out = ["particles", "tracers"]
    if any(not is_mesh(s) and s["resolved_case"]["values"].get("sph.geometry") != "axisymmetric" for s in summaries):
        out.append("ring means")
    if all((s.get("layer") or {}).get("names") for s in summaries):
        out.append("layer")
    return out


def is_mesh(summary) -> bool:
    return summary.get("method") == "fem"


def disorder_series(V, u0):
    """D(t) of the module docstring: Σ_i max(0, v_i − v_{i+1}) / u0."""
    return np.maximum(0.0, V[:-1] - V[1:]).sum(axis=0) / u0


def smooth(y, width: int):
    """The centred moving mean of `y` over `width` samples (shorter at the ends)."""
    if width <= 1:
        return np.asarray(y, dtype=float).copy()
    kernel = np.ones(width)
    num = np.convolve(y, kernel, mode="same")
    den = np.convolve(np.ones_like(y), kernel, mode="same")
    return num / den


def noise_floor(delta_slow, sigma):
    """E[max(0, −δ − ε)] − max(0, −δ) summed over the pairs, ε ~ N(0, σ²): the disorder that noise
    of rms σ would add to lines whose slow difference is δ (module docstring)."""
    out = np.zeros(delta_slow.shape[1])
    for d, s in zip(delta_slow, sigma):
        if s <= 0.0:
            continue
        z = d / s
        expected = s * np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi) - d * ndtr(-z)
        out += expected - np.maximum(0.0, -d)
    return out


def autocorrelation_time(x) -> float:
    """The integrated autocorrelation time of `x` in samples, 1 + 2Σρ_k summed until ρ first
    drops below 0 (at least 1)."""
    y = np.asarray(x, dtype=float) - np.mean(x)
    n = len(y)
    if n < 4 or not np.any(y):
        return 1.0
    f = np.fft.rfft(y, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    if acf[0] <= 0.0:
        return 1.0
    acf /= acf[0]
    below = np.flatnonzero(acf < 0.0)
    k = below[0] if below.size else n
    return max(1.0, 1.0 + 2.0 * float(acf[1:k].sum()))


def block_bootstrap(x, block: int, replicates: int, seed: int = 0) -> float:
    """The half-width of the 95 % interval of mean(x) by the moving-block bootstrap (Künsch 1989)
    with blocks of `block` samples: replicates of ⌈n/block⌉ blocks drawn with replacement."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    block = int(min(max(block, 1), n))
    starts = n - block + 1
    k = int(math.ceil(n / block))
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, starts, size=(replicates, k))
    csum = np.concatenate([[0.0], np.cumsum(x)])
    sums = (csum[picks + block] - csum[picks]).sum(axis=1)
    means = sums / (k * block)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return 0.5 * float(hi - lo)


@dataclasses.dataclass
class WindowDisorder:
    """One record's disorder over one window (module docstring); D, floor, X in units of u0."""
    window: str
    start: float
    end: float
    D: float
    floor: float
    X: float
    U_time: float           # X̄'s bootstrap half-width over time
    crossings: int | None   # beyond band_sigmas·σ (None: not counted)
    sign_changes: int
    noise: list             # σ_i / u0 of each neighbouring pair
    block: int              # the bootstrap's block, samples
    covered: float          # µs of the window the record covers


def neighbour_differences(V, decl):
    """(δ_i = v_{i+1} − v_i, its part slower than decl['smoothing'] µs, the rest: the noise) of
    each neighbouring pair, over the whole record, so that a window's edge does not shorten the
    mean."""
    width = max(1, int(round(float(decl["smoothing"]) / SAMPLE_DT)))
    delta = V[1:] - V[:-1]
    slow = np.array([smooth(d, width) for d in delta])
    return delta, slow, delta - slow


def window_disorder(t, V, u0, window, decl, count=True) -> WindowDisorder | None:
    """The disorder of lines V (on t) over `window` = (id, start, end); None below half the
    window covered. `count` False leaves the crossings uncounted (None): the power's trials read
    X̄ and U only."""
    wid, start, end = window
    keep = (t >= start - 1e-9) & (t <= end + 1e-9)
    covered = float(t[keep][-1] - t[keep][0]) if keep.sum() >= 2 else 0.0
    if covered < 0.5 * (end - start):
        return None
    delta, slow, fast = neighbour_differences(V, decl)
    sigma = np.sqrt(np.mean(fast[:, keep] ** 2, axis=1))
    D = disorder_series(V[:, keep], u0)
    floor = noise_floor(slow[:, keep], sigma) / u0
    X = D - floor
    tau = autocorrelation_time(X)
    block = int(math.ceil(2.0 * tau))
    u_time = block_bootstrap(X, block, int(decl["bootstrap"]))
    band = float(decl["band_sigmas"]) * sigma
    tk = t[keep]
    crossings = (sum(len(crossings_beyond(tk, V[i, keep], V[i + 1, keep], band[i])) for i in range(len(band)))
                 if count else None)
    sign_changes = int(sum(np.count_nonzero(np.diff(np.sign(d[keep])) != 0) for d in delta))
    return WindowDisorder(wid, start, end, float(D.mean()), float(floor.mean()), float(X.mean()), u_time,
                          crossings, sign_changes, (sigma / u0).tolist(), block, covered)


def record_disorder(history, summary, line_set, decl, inject=None) -> list:
    """[WindowDisorder or None] of one record over the declared windows; `inject(t, V, u0, sign)`,
    if given, returns the lines with synthetic tangling or noise added (power_of; a layer passes
    its layer_signs), whose trials count no crossings."""
    t, V = lines_of(history, summary, line_set)
    u0 = velocity_scale(summary)
    if inject is not None:
        V = inject(t, V, u0, layer_signs(summary) if line_set == "layer" else None)
    return [window_disorder(t, V, u0, w, decl, count=inject is None) for w in decl["windows"]]


# ---- A family of records: levels (by spacing) and members (same spacing) -------------------

WITHIN_SCATTER = "levels within their scatter"


@dataclasses.dataclass
class FamilyDisorder:
    """A family's disorder over one window: the finest level's member mean of X̄ with
    U = √(U_time² + U_num² + U_ens²) (U_num from the levels' X̄ through the convergence
    classifier, or their range where they differ by less than their own time scatter, None
    below two levels; U_ens the member spread of the finest level with two members or more,
    None without one), D̄ and the crossings of its member 0, and `detected` = X̄ − U > 0."""
    window: str
    start: float
    end: float
    D: float | None
    X: float | None
    U: float | None
    U_time: float | None
    U_num: float | None
    U_ens: float | None
    klass: str | None
    levels: list            # [(spacing, members, X̄ mean)] coarsest first
    crossings: int | None
    sign_changes: int | None
    noise: list | None
    detected: bool | None
    note: str = ""


def group_levels(records):
    """{spacing: [index into records]} of (history, summary) records, coarsest first."""
    from ..vv.quantities import spacing_of

    out = {}
    for k, (_, summary) in enumerate(records):
        out.setdefault(spacing_of(summary), []).append(k)
    return dict(sorted(out.items(), key=lambda kv: -kv[0]))


def family_disorder(records, line_set, decl, formal_order=1.0, per_record=None) -> list:
    """[FamilyDisorder] of (history, summary) records over the declared windows. `per_record`:
    precomputed [[WindowDisorder]] in the order of `records` (the power trials pass theirs)."""
    from ..vv.convergence import convergence
    from .horizon import spread_of

    if per_record is None:
        per_record = [record_disorder(h, s, line_set, decl) for h, s in records]
    levels = group_levels(records)
    out = []
    for w, (wid, start, end) in enumerate(decl["windows"]):
        rows = []
        for spacing, members in levels.items():
            values = [per_record[k][w] for k in members]
            values = [v for v in values if v is not None]
            if values:
                rows.append((spacing, values))
        if not rows:
            out.append(FamilyDisorder(wid, start, end, None, None, None, None, None, None, None, [], None, None,
                                      None, None, "no record covers half the window"))
            continue
        means = [(sp, len(v), float(np.mean([x.X for x in v]))) for sp, v in rows]
        fine_spacing, fine = rows[-1]
        X = means[-1][2]
        u_time = float(np.sqrt(np.mean([x.U_time ** 2 for x in fine])) / math.sqrt(len(fine)))
        # The ensemble term from the finest level with two members or more: a finest level run
        # once takes its spread from the level below (its perturbation's effect one spacing
        # coarser), and says so.
        with_members = [(sp, v) for sp, v in rows if len(v) >= 2]
        u_ens = spread_of([x.X for x in with_members[-1][1]])[1] if with_members else None
        ens_note = ("" if len(fine) >= 2 or not with_members else
                    f"U_ens from the {len(with_members[-1][1])} members at spacing {with_members[-1][0]:.3g} cm")
        klass, u_num, note = None, None, ""
        # Each level's scatter: its time interval, and its noise floor, a model trusted to its own size.
        level_u = [float(math.hypot(np.sqrt(np.mean([x.U_time ** 2 for x in v])) / math.sqrt(len(v)),
                                    np.mean([x.floor for x in v]))) for _, v in rows]
        spread = max(m[2] for m in means) - min(m[2] for m in means)
        if len(means) >= 2 and spread <= max(level_u):
            # Levels apart by less than their own time scatter order nothing the classifier could
            # read (it would call round-off an oscillation): their range bounds the term.
            klass, u_num = WITHIN_SCATTER, spread
        elif len(means) >= 2:
            conv = convergence([m[0] for m in means][::-1], [m[2] for m in means][::-1], formal_order)
            klass = conv.klass
            u_num = conv.uncertainty
            if u_num is None:
                note = f"the levels are not verified ({conv.klass})"
        else:
            note = "one level: no discretisation term"
        note = "; ".join(n for n in (note, ens_note) if n)
        terms = [u_time] + [u for u in (u_num, u_ens) if u is not None]
        U = float(math.sqrt(sum(u * u for u in terms))) if (len(means) < 2 or u_num is not None) else None
        first = fine[0]
        out.append(FamilyDisorder(wid, start, end, float(np.mean([x.D for x in fine])), X, U, u_time, u_num, u_ens,
                                  klass, means, first.crossings, first.sign_changes, first.noise,
                                  None if U is None else bool(X - U > 0.0), note))
    return out


# ---- Power: synthetic tangling of known size put into the records ---------------------------

def alternating_tangling(amplitude, rate, phase):
    """v_i += A·u0·s_i·sin(2π·rate·t + phase), s_i = (−1)^i: neighbours swing against each other,
    so each neighbouring difference swings by 2A and the pair crosses wherever 2A exceeds its
    separation. A layer's lines (`sign`, layer_signs) carry the same field of r: ±1 at the
    paper's six radii and linear between, so the tangling put in is the same flow's, sampled
    finer, not one that alternates from each line to the next."""
    def inject(t, V, u0, sign=None):
        sign = np.where(np.arange(V.shape[0]) % 2 == 0, 1.0, -1.0) if sign is None else np.asarray(sign)
        return V + amplitude * u0 * sign[:, None] * np.sin(2.0 * math.pi * rate * t + phase)[None, :]
    return inject


def layer_signs(summary):
    """The alternating tangling's s(r0) on the record's bottom layer: ±1 at the paper's six radii
    (the probes' r0), linear between them and held beyond."""
    paper_r0 = [summary["probes"][p]["r0"] for p in PAPER_LINES]
    alternate = [1.0 if k % 2 == 0 else -1.0 for k in range(len(PAPER_LINES))]
    return np.interp(line_radii0(summary, "layer"), paper_r0, alternate)


def correlated_noise(amplitude, time_scale, seed):
    """v_i += an Ornstein–Uhlenbeck process of rms A·u0 and correlation time `time_scale` µs,
    independent for each line (seeded: the same trial is the same noise)."""
    def inject(t, V, u0, sign=None):
        rng = np.random.default_rng(seed)
        a = math.exp(-SAMPLE_DT / time_scale)
        xi = rng.standard_normal(V.shape)
        out = np.empty_like(V)
        out[:, 0] = xi[:, 0]
        for k in range(1, V.shape[1]):
            out[:, k] = a * out[:, k - 1] + math.sqrt(1.0 - a * a) * xi[:, k]
        return V + amplitude * u0 * out
    return inject


def paper_amplitude(records, line_set, window) -> float:
    """Fig. 7's size in a window (tolerances.toml [open_question]): the largest mean |v_{i+1} − v_i|
    of a neighbouring pair over the window, on the family's finest record, in u0. Each
    difference then swings by twice the widest separation, so every pair inverts, by as much
    as its own separation or more. Fig. 7 plots the paper's six lines, so a layer takes the
    size of the particles' lines (its tangling put in is the same field: layer_signs)."""
    line_set = "particles" if line_set == "layer" else line_set
    history, summary = records[list(group_levels(records).values())[-1][0]]
    t, V = lines_of(history, summary, line_set)
    keep = (t >= window[1]) & (t <= window[2])
    if keep.sum() < 2:
        return math.nan
    return float(np.max(np.abs(np.mean(V[1:, keep] - V[:-1, keep], axis=1)))) / velocity_scale(summary)


def _told_apart(clean: FamilyDisorder, injected: FamilyDisorder) -> bool:
    """Whether the rule tells injected records from the recorded ones: the excess disorder grows
    by more than the two estimates' combined U."""
    if clean.X is None or injected.X is None or clean.U is None or injected.U is None:
        return False
    return injected.X - clean.X > math.hypot(clean.U, injected.U)


def power_of(records, line_set, decl, make_injection, formal_order=1.0, clean=None) -> list:
    """Per declared window, the smallest amplitude of `decl['power_amplitudes']` that the rule
    tells apart in at least decl['detect_fraction'] of decl['power_trials'] trials, None when
    none is; `make_injection(amplitude, trial)` gives a trial's injection. The grid is climbed
    from below and a window stops at its first amplitude detected. `clean`: the family's own
    family_disorder, when the caller has it."""
    if clean is None:
        clean = family_disorder(records, line_set, decl, formal_order)
    trials, need = int(decl["power_trials"]), float(decl["detect_fraction"])
    quick = dict(decl, bootstrap=min(int(decl["bootstrap"]), 200))
    power = [None] * len(decl["windows"])
    for amplitude in decl["power_amplitudes"]:
        open_windows = [w for w in range(len(power)) if power[w] is None and clean[w].X is not None]
        if not open_windows:
            break
        hits = np.zeros(len(power))
        for trial in range(trials):
            inject = make_injection(float(amplitude), trial)
            per_record = [record_disorder(h, s, line_set, quick, inject) for h, s in records]
            injected = family_disorder(records, line_set, quick, formal_order, per_record)
            for w in open_windows:
                hits[w] += _told_apart(clean[w], injected[w])
        for w in open_windows:
            if hits[w] >= need * trials:
                power[w] = float(amplitude)
    return power


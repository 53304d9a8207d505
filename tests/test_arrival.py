"""The amplitude-independent SPH arrival (design §7): impact.probes.arrival_lag and the
sph.arrival checks built on it, on synthetic histories with a known lag."""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.vv.checks import evaluate, load_tolerances
from comparisons.vv.runs import Run
from impact.probes import arrival_lag

# The paper's layer 8 (z0 of p2_L8) and Us = C + S1·u of the paper case (design §7 table).
Z = 0.3515625
US = 0.55199
TRAVEL = Z / US                      # z/Us ≈ 0.637 µs
H0 = 0.05873                         # the paper layout's h0 (cm) at resolution 1
# 1 % of z/Us is 10 steps of the lag search (its step is 2z/Us / LAG_SAMPLES = z/Us / 1000):
# the search and its parabola refinement alone are good to well under one step; the rest of
# the margin is for what a smear does near the window's edges and to the linear
# interpolation of the coarse, uneven samples below.
LAG_TOL = 0.01 * TRAVEL


def reference_pressure(t):
    """A FEM-like history at layer 8: a +/− doublet (about 0.12 µs long) arriving at z/Us,
    then a broad later wave inside the window [0, 2z/Us]."""
    x = (t - TRAVEL) / 0.03
    return 0.0125 * (-x * np.exp(-x * x) + 0.4 * np.exp(-(((t - 1.6 * TRAVEL) / 0.15) ** 2)))


def smeared(t, sigma):
    """reference_pressure convolved with a Gaussian of standard deviation sigma (µs), as a
    kernel of support 2h smears a front over about h/Us; by quadrature, exact to ~1e-6."""
    s = np.linspace(-6.0 * sigma, 6.0 * sigma, 1201)
    w = np.exp(-0.5 * (s / sigma) ** 2)
    return (reference_pressure(t[:, None] - s[None, :]) * w).sum(axis=1) / w.sum()


def uneven_times(t_end, dt, seed):
    """Sample times from 0 with steps between 0.5 and 1.5 dt, as a CFL time step gives."""
    rng = np.random.default_rng(seed)
    steps = dt * rng.uniform(0.5, 1.5, size=int(2 * t_end / dt) + 10)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    return t[: np.searchsorted(t, t_end) + 1]


T_REF = uneven_times(2.0 * TRAVEL + 0.05, 0.008, seed=1)      # the FEM's step is about 0.008 µs
T_SPH = uneven_times(4.0 * TRAVEL, 0.0145, seed=2)            # the SPH's about 0.0145 µs
SIGMA = 0.5 * H0 / US                                          # h0/(2Us) ≈ 0.053 µs


@pytest.mark.parametrize("lag", [-0.3 * TRAVEL, -0.05, 0.0, 0.08, 0.3 * TRAVEL])
def test_known_lag_of_a_smeared_scaled_copy_is_recovered(lag):
    p_ref = reference_pressure(T_REF)
    p = 0.2 * smeared(T_SPH - lag, SIGMA)
    tau, corr = arrival_lag(T_REF, p_ref, T_SPH, p, Z, US)
    assert tau == pytest.approx(lag, abs=LAG_TOL)
    # Smeared to a fraction of its amplitude, the copy still has the reference's shape: its
    # correlation is above the declared resolution threshold, and below 1 (it is smeared).
    min_corr = _arrival_entry("sph.arrival.p2_L8")["min_correlation"]
    assert min_corr <= corr < 1.0


def test_an_exact_copy_correlates_one_at_its_lag():
    lag = 0.1
    tau, corr = arrival_lag(T_REF, reference_pressure(T_REF), T_SPH, reference_pressure(T_SPH - lag), Z, US)
    # The same shape on two uneven grids: only the linear interpolation of the ~0.01-µs
    # samples of a 0.03-µs-wide doublet separates the two; it costs under 1e-3 of correlation
    # (5e-4 measured), so 0.005 allows other random sample times.
    assert tau == pytest.approx(lag, abs=LAG_TOL)
    assert corr == pytest.approx(1.0, abs=0.005)


def test_amplitude_does_not_change_the_lag_or_the_correlation():
    p_ref = reference_pressure(T_REF)
    base = smeared(T_SPH - 0.07, SIGMA)
    tau1, corr1 = arrival_lag(T_REF, p_ref, T_SPH, base, Z, US)
    for scale in (0.2, 0.05, 7.0):
        tau, corr = arrival_lag(T_REF, p_ref, T_SPH, scale * base, Z, US)
        # The normalised correlation is scale-free in exact arithmetic; what is left is
        # floating-point rounding, many orders below a µs.
        assert tau == pytest.approx(tau1, abs=1e-9)
        assert corr == pytest.approx(corr1, abs=1e-12)
    # Scaling the reference does not change it either.
    tau, corr = arrival_lag(T_REF, 3.0 * p_ref, T_SPH, base, Z, US)
    assert tau == pytest.approx(tau1, abs=1e-9) and corr == pytest.approx(corr1, abs=1e-12)


def test_an_unrelated_history_correlates_below_the_threshold():
    p_ref = reference_pressure(T_REF)
    min_corr = _arrival_entry("sph.arrival.p2_L8")["min_correlation"]
    rng = np.random.default_rng(3)
    unrelated = {
        "a sine of unrelated period": 0.002 * np.sin(2.0 * np.pi * T_SPH / 0.37),
        "white noise": 0.002 * rng.standard_normal(T_SPH.size),
    }
    for name, p in unrelated.items():
        _, corr = arrival_lag(T_REF, p_ref, T_SPH, p, Z, US)
        # The declared threshold tells these apart from the smeared copies above.
        assert corr < min_corr, name
    # A flat history has no shape at all: correlation 0 (not a division by zero).
    assert arrival_lag(T_REF, p_ref, T_SPH, np.zeros_like(T_SPH), Z, US)[1] == 0.0


def test_histories_that_do_not_cover_the_shifted_window_are_refused():
    p_ref = reference_pressure(T_REF)
    short = T_SPH[T_SPH <= 2.9 * TRAVEL]              # the latest shifted window ends at 3z/Us
    with pytest.raises(ValueError, match="before 2z/Us"):
        arrival_lag(T_REF, p_ref, short, reference_pressure(short), Z, US)
    ref_short = T_REF[T_REF <= 1.5 * TRAVEL]
    with pytest.raises(ValueError, match="reference history covers"):
        arrival_lag(ref_short, reference_pressure(ref_short), T_SPH, reference_pressure(T_SPH), Z, US)
    late = T_SPH[T_SPH >= 0.1]
    with pytest.raises(ValueError, match="after the contact"):
        arrival_lag(T_REF, p_ref, late, reference_pressure(late), Z, US)


# --- the sph.arrival checks on synthetic records ---------------------------------------------

def _arrival_entry(check_id):
    return next(e for e in load_tolerances()["check"] if e["id"] == check_id)


def _fake_run(method, t, p):
    summary = {"method": method, "probes": {"p2_L8": {"z0": Z}}}
    if method == "sph":
        summary.update(h0=H0, spacing=H0 / 1.3)
    else:
        summary["element_size"] = [0.01, 0.01]
    label = f"{method} fake"
    return Run(label, method, Path(label), summary, pd.DataFrame({"t": t, "p2_L8.p": p}),
               1 if method == "sph" else None)


def _evaluate_arrival(runs, paper_case):
    tol = load_tolerances()
    tol["check"] = [_arrival_entry("sph.arrival.p2_L8")]
    return evaluate(paper_case, runs, tol)


def test_arrival_check_judges_the_lag_against_the_kernel_travel_time(paper_case):
    fem = _fake_run("fem", T_REF, reference_pressure(T_REF))
    limit = 2.0 * H0 / paper_case.shock_speed()
    for lag, status in ((0.05, "PASS"), (-0.05, "PASS"), (1.5 * limit, "FAIL")):
        sph = _fake_run("sph", T_SPH, 0.2 * smeared(T_SPH - lag, SIGMA))
        (r,) = _evaluate_arrival([sph, fem], paper_case)
        assert r.kind == "gate" and r.status == status, r.detail
        assert r.value == pytest.approx(abs(lag), abs=LAG_TOL)     # as in the lag tests
        assert r.limit == pytest.approx(limit, rel=1e-12)          # the same formula: rounding only
        assert f"{limit:.4g} µs" in r.detail


def test_an_unresolved_front_is_a_gate_that_cannot_be_evaluated(paper_case):
    # A flat SPH history has no front: its "lag" is noise, and the gate must say it cannot
    # evaluate (failing make check) rather than pass or turn into a finding.
    fem = _fake_run("fem", T_REF, reference_pressure(T_REF))
    flat = _fake_run("sph", T_SPH, np.zeros_like(T_SPH))
    (r,) = _evaluate_arrival([flat, fem], paper_case)
    assert r.kind == "gate" and r.status == "NOT EVALUATED" and r.fails_check
    assert r.detail.startswith("cannot evaluate: front not resolved: ")
    assert "does not rise" in r.detail and "correlation 0.000 <" in r.detail


def test_arrival_check_needs_a_fem_run(paper_case):
    sph = _fake_run("sph", T_SPH, smeared(T_SPH, SIGMA))
    (r,) = _evaluate_arrival([sph], paper_case)
    assert r.status == "NOT EVALUATED" and "needs a FEM run" in r.detail
    assert r.fails_check          # a gate that cannot be evaluated fails, it does not pass silently

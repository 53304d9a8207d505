"""The SPH solver against conservation laws and the analytic anchors of design §7."""
import math
import platform
import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

from impact.case import load_case
from impact.probes import arrival_time, bottom_centre_probe, plateau_pressure
from impact.reading import read_history, read_snapshots, read_summary
from sph.neighbours import build_cells, neighbour_list
from sph.pair_terms import PairScheme
from sph.rates import momentum_rate
from sph.run import run

from .conftest import PAPER


def _plateau_error(case, out):
    h = read_history(out)
    probe = bottom_centre_probe(case.probes)
    plateau = plateau_pressure(h["t"], h[f"{probe}.p"], case.radius, case["material.eos.C"])
    return plateau / case.water_hammer_pressure() - 1.0


def _arrival_error(case, out, probe):
    """(measured − z/Us, allowed): a front is smeared over the kernel support, so an SPH
    probe can see it up to one support radius 2h0 early or late: |error| ≤ 2h0/Us."""
    s, h = read_summary(out), read_history(out)
    z0, Us = s["probes"][probe]["z0"], case.shock_speed()
    t_arr = arrival_time(h["t"], h[f"{probe}.p"], z0, Us)
    return t_arr - z0 / Us, 2.0 * s["h0"] / Us


def _conservation_checks(case, out):
    s, h = read_summary(out), read_history(out)
    assert s["status"] == "complete", s["message"]
    # Masses never change in SPH and the Voronoi masses sum to ρ0πR²H (design §4: 1e-4).
    t_snap, vtu = read_snapshots(out)[-1]
    snap = meshio.read(vtu)
    exact_mass = case.rho0 * math.pi * case.radius**2 * case.height
    assert snap.point_data["mass"].sum() == pytest.approx(exact_mass, rel=1e-4)
    # Total energy: pairwise-conservative rates, central differences and a trapezoidal
    # closed-form energy update: drift only from O(Δt²) terms; 1 % as the sph.energy gate
    # (comparisons/tolerances.toml).
    e = h["energy.total"].to_numpy()
    assert np.abs(e / e[0] - 1).max() < 0.01
    assert e[0] == pytest.approx(0.5 * exact_mass * case.velocity**2, rel=1e-4)
    # No particle below the wall: the run's own check stops at the first one (status
    # "failed"), so "complete" covers every step; the last snapshot confirms it.
    assert snap.points[:, 2].min() >= 0.0
    # Lateral momentum: real pairs are antisymmetric and mirror pairs cancel in x, y, so it
    # stays at round-off of the axial momentum M·u.
    m, v = snap.point_data["mass"], snap.point_data["velocity"]
    lateral = np.abs((m[:, None] * v[:, :2]).sum(axis=0)).max()
    assert lateral < 1e-9 * exact_mass * case.velocity
    # design §2.3: dh/dt = (h/3)∇·v keeps h ∝ ρ^(−1/3); the explicit update of h and ρ
    # keeps h·ρ^(1/3) to first order in Δρ/ρ per step (~1e-3), so 1 % bounds the drift.
    hr = snap.point_data["h"] * snap.point_data["density"] ** (1 / 3)
    assert np.abs(hr / (s["h0"] * case.rho0 ** (1 / 3)) - 1).max() < 0.01


def test_paper_case_conserves_mass_energy_momentum(paper_run_res1):
    case, out, _ = paper_run_res1
    _conservation_checks(case, out)
    assert read_summary(out)["t_reached"] == pytest.approx(10.95)


def test_plateau_resolution_1_within_15_percent(paper_run_res1):
    case, out, _ = paper_run_res1
    # design §7: at resolution 1 the kernel support is half the radius, so the release
    # arrives early and SPH overshoots; 15 % is design §7's allowance for the resolution-1 plateau.
    assert abs(_plateau_error(case, out)) < 0.15


def test_plateau_converges_with_resolution(family_run_res1, family_run_res2):
    e1 = _plateau_error(*family_run_res1[:2])
    e2 = _plateau_error(*family_run_res2[:2])
    # Halving the spacing halves the smoothing of the wall start-up: the error must fall.
    assert abs(e2) < abs(e1)
    assert abs(e2) < 0.15


@pytest.mark.parametrize("probe", ["p2_L8", "p2_L12"])
def test_shock_arrival_lag_within_kernel_support_and_converging(family_run_res1, family_run_res2, fem_paper_run,
                                                                 probe):
    """design §7: the SPH front's timing as the lag of best correlation with the FEM pressure
    over [0, 2z/Us] (amplitude-free): a kernel-smoothed front lies within the support 2h0 of
    the sharp one, |τ| ≤ 2h0/Us, and the lag must shrink as the spacing halves."""
    from impact.probes import arrival_lag

    _, fem_out = fem_paper_run
    hf, sf = read_history(fem_out), read_summary(fem_out)
    lags = []
    for case, out, _ in (family_run_res1, family_run_res2):
        h, s = read_history(out), read_summary(out)
        tau, corr = arrival_lag(hf["t"], hf[f"{probe}.p"], h["t"], h[f"{probe}.p"], sf["probes"][probe]["z0"],
                                case.shock_speed())
        assert corr >= 0.5          # the front is resolved (tolerances.toml min_correlation)
        assert abs(tau) <= 2.0 * s["h0"] / case.shock_speed()
        lags.append(abs(tau))
    assert lags[1] < lags[0]


OTHER_CASE = """
name = "other"
[geometry]
shape = "cylinder"
radius = "3 mm"
height = "0.6 cm"
[impact]
velocity = "150 m/s"
[material]
density = "2.5 g/cm^3"
viscosity = "1.18 mPa*s"
[material.eos]
model = "gruneisen"
C = "0.5386 cm/us"
S1 = 1.339
S2 = 0.0
S3 = 0.0
gamma0 = 1.97
a = 0.48
E0 = 0.0
[sph]
layout = "rings"
t_end = "1.2 us"
snapshots = ["1.2 us"]
[fem]
t_end = "1 us"
[[probes]]
name = "centre"
r = "0 cm"
z = "0.02 cm"
[[probes]]
name = "mid"
r = "0.05 cm"
z = "0.3 cm"
"""


@pytest.fixture(scope="module")
def other_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("other")
    (d / "other.toml").write_text(OTHER_CASE)
    case = load_case(d / "other.toml")
    out = d / "run"
    run(case, out, quiet=True)
    return case, out


def test_other_cylinder_conservation(other_run):
    _conservation_checks(*other_run)


def test_other_cylinder_shock_arrival(other_run):
    case, out = other_run
    err, allowed = _arrival_error(case, out, "mid")
    assert abs(err) < allowed


def test_runs_are_deterministic(tmp_path):
    case = load_case(PAPER, {"sph.t_end": 1.0, "sph.snapshots": ["0 us", "0.5 us", "1 us"]})
    a, b = tmp_path / "a", tmp_path / "b"
    run(case, a, quiet=True)
    run(case, b, quiet=True)
    # Gather-form kernels sum each particle's partners in a fixed order: bitwise equal.
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()
    for (ta, pa), (tb, pb) in zip(read_snapshots(a), read_snapshots(b)):
        ma, mb = meshio.read(pa), meshio.read(pb)
        assert ta == tb and np.array_equal(ma.points, mb.points)
        for key in ma.point_data:
            assert np.array_equal(ma.point_data[key], mb.point_data[key])


def _lattice(n=12, dx=0.05, rho0=2.5):
    """A cubic lattice of n³ particles, spacing dx, h = 1.3dx: (x, h, m, ρ, the interior
    particles whose kernel support is full)."""
    idx = np.arange(n) * dx
    x = np.array(np.meshgrid(idx, idx, idx, indexing="ij")).reshape(3, -1).T.copy()
    N = len(x)
    h = np.full(N, 1.3 * dx)
    interior = np.all((x > 3 * dx - 1e-12) & (x < (n - 4) * dx + 1e-12), axis=1)
    return x, h, np.full(N, rho0 * dx**3), np.full(N, rho0), interior


def test_momentum_equation_reproduces_a_pressure_gradient():
    """design §2 correction 2: with the squares, v̇ = −∇p/ρ. A cubic lattice with a linear
    pressure p = p0 + g·z must accelerate interior particles at −g/ρ (the paper's eq. 7
    without squares would give −g, wrong by the factor ρ = 2.5)."""
    rho0, p0, g = 2.5, 0.01, 0.02
    x, h, m, rho, interior = _lattice(rho0=rho0)
    N = len(x)
    p = p0 + g * x[:, 2]
    c = np.full(N, 0.5)
    v = np.zeros((N, 3))
    origin, dims, cs, order = build_cells(x, 2 * h.max())
    start, index = neighbour_list(x, h, N, 2 * h.max(), origin, dims, cs, order)
    acc, _, _ = momentum_rate(x, v, m, rho, p, c, h, np.ones(N), np.full(N, 2.0), N, start, index, PairScheme())
    # On a lattice the discrete kernel moment Σ(m/ρ)x⊗∇W is −I to a few per cent at
    # h = 1.3dx; 5 % separates the correct form from the unsquared one (150 % off).
    assert acc[interior, 2] == pytest.approx(-g / rho0, rel=0.05)
    assert np.abs(acc[interior, :2]).max() < 1e-10


@pytest.mark.parametrize("cell_ordered", [True, False])
def test_half_neighbour_list_holds_every_pair_once(cell_ordered):
    """The list contract the pair-symmetric kernels rely on: every pair of queried particles
    with |x_I − x_J| < h_I + h_J appears exactly once, under the lower index, and every
    (queried, other) pair under the queried one; nothing else. Checked against brute force,
    with the queried particles stored in cell order (the skip of earlier cells applies) and
    shuffled (it must not)."""
    rng = np.random.default_rng(7)
    n_query, n_other = 400, 80
    x = rng.random((n_query + n_other, 3))
    h = 0.06 + 0.03 * rng.random(n_query + n_other)
    reach = 2 * h.max()
    if cell_ordered:
        order = build_cells(x, reach)[3]
        real = order[order < n_query]
        x = np.concatenate((x[real], x[n_query:]))
        h = np.concatenate((h[real], h[n_query:]))
    origin, dims, cs, order = build_cells(x, reach)
    start, index = neighbour_list(x, h, n_query, reach, origin, dims, cs, order)
    listed = {(i, int(j)) for i in range(n_query) for j in index[start[i]:start[i + 1]]}
    assert len(listed) == len(index)                       # no pair twice
    d = np.linalg.norm(x[:n_query, None, :] - x[None, :, :], axis=2)
    close = d < h[:n_query, None] + h[None, :]
    expected = {(i, j) for i, j in zip(*np.nonzero(close)) if j > i}
    assert listed == expected
    # The one-pass search (room from an expected count, ample or far too small) must give
    # the very same list as the counting search.
    for expected_pairs in (len(index), 1):
        start2, index2 = neighbour_list(x, h, n_query, reach, origin, dims, cs, order, expected_pairs)
        assert np.array_equal(start2, start) and np.array_equal(index2, index)


def test_viscosity_switch_relaxes_to_its_balance():
    """Morris–Monaghan α̇ = −(α − α_min)k + s(α_max − α), k = ℓc/h, s = max(ρ̇/ρ, 0): with no
    compression α decays towards α_min at rate k; under steady compression s the rate
    vanishes at α* = (k·α_min + s·α_max)/(k + s) (algebra, so only round-off is allowed)."""
    from sph.particle_rates import viscosity_switch_rate

    h, c, rho = np.full(3, 0.06), np.full(3, 0.54), np.full(3, 2.5)
    k, s = 0.2 * 0.54 / 0.06, 0.5
    star = (k * 0.05 + s * 1.0) / (k + s)
    alpha = np.array([1.0, 0.05, star])
    rho_dot = np.array([0.0, -0.3, s * 2.5])
    rate = viscosity_switch_rate(alpha, 0.05, 1.0, 0.2, h, c, rho, rho_dot)
    assert rate[0] == pytest.approx(-0.95 * k, rel=1e-12)
    assert rate[1] == 0.0                       # expansion is no source; α_min is a fixed point
    assert abs(rate[2]) < 1e-12


@pytest.mark.integration      # five whole runs of the paper case
def test_every_viscosity_switch_dissipates_less_than_constant_alpha(tmp_path):
    """A constant α = 1 acts as a viscosity ν ≈ αhc/10 wherever particles approach, the
    spreading flow included; each switch lowers α away from compression (Morris–Monaghan in
    time, Balsara where the flow shears), so more kinetic energy survives the same 8 µs
    (one-sided and physical: less artificial dissipation; 2 % is far above the runs' round-off,
    they are deterministic)."""
    kept = {}
    for switch in ("none", "morris_monaghan", "balsara", "morris_monaghan_balsara"):
        case = load_case(PAPER, {"sph.t_end": 8.0, "sph.av_switch": switch})
        s = run(case, tmp_path / switch, quiet=True)
        e = read_history(tmp_path / switch)
        kept[switch] = e["energy.kinetic"].iloc[-1] / e["energy.kinetic"].iloc[0]
        assert s["status"] == "complete" and abs(s["energy_relative_error"]) < 0.01
    for switch in ("morris_monaghan", "balsara", "morris_monaghan_balsara"):
        assert kept[switch] > 1.02 * kept["none"], (switch, kept)


def test_blow_up_diagnosis_names_the_first_bad_particle():
    from sph.diagnose import diagnose as _diagnose

    n = 5
    x = np.zeros((n, 3)) + 0.1
    v = np.zeros((n, 3))
    rho, e, h = np.full(n, 2.5), np.zeros(n), np.full(n, 0.06)
    ids = np.array([10, 11, 12, 13, 14])
    assert _diagnose(x, v, rho, e, h, 0.06, 1.0, ids) is None
    rho[3] = 0.0
    x[2, 2] = -0.01
    # Checks run in order (non-finite, density, h, wall): the density one fires first.
    msg = _diagnose(x, v, rho, e, h, 0.06, 1.0, ids)
    assert msg.startswith("density <= 0 at t = 1 us: particle 13")
    v[4, 0] = np.nan
    assert _diagnose(x, v, rho, e, h, 0.06, 1.0, ids).startswith("non-finite state at t = 1 us: particle 14")


def test_profile_times_passes_the_loop_really_calls():
    """`python -m sph.profile` times the loop's passes by name: each must exist in a module
    it patches (sph.run, sph.rz_run, sph.step or sph.particle_run), or the profile would silently report it as
    Python overhead."""
    from sph.profile import MODULES, PASSES

    assert [name for name in PASSES if not any(callable(getattr(m, name, None)) for m in MODULES)] == []


def test_balsara_limiter_tells_compression_from_rotation():
    """Balsara's f = |∇·v|/(|∇·v| + |∇×v| + 1e-4c/h) on a lattice: a uniform compression
    v = −εx (∇·v = −3ε, ∇×v = 0) gives f = 1 and a rigid rotation v = ω × x (∇·v = 0,
    |∇×v| = 2ω) gives f = 0, each to the lattice's discrete-moment error (a few per cent
    at h = 1.3dx, as in the momentum test); the SPH curl itself must be 2ω to 5 %."""
    from sph.particle_rates import balsara_factor
    from sph.rates import NO_GRADIENT, continuity_and_heating_rates

    x, h, m, rho, interior = _lattice()
    N = len(x)
    c = np.full(N, 0.5)
    origin, dims, cs, order = build_cells(x, 2 * h.max())
    start, index = neighbour_list(x, h, N, 2 * h.max(), origin, dims, cs, order)
    eps, omega = 0.01, 0.02
    centre = x.mean(axis=0)
    ones = np.ones(N)
    results = {}
    for name, v in (("compression", -eps * (x - centre)),
                    ("rotation", omega * np.column_stack([-(x[:, 1] - centre[1]), x[:, 0] - centre[0], np.zeros(N)]))):
        rho_dot, _, _, curl, _ = continuity_and_heating_rates(x, v, m, rho, ones, c, h, 0 * ones, 0 * ones, N, start,
                                                              index, PairScheme(want_curl=True), NO_GRADIENT)
        results[name] = (rho_dot, curl, balsara_factor(rho, rho_dot, curl, c, h))
    rho_dot, curl, f = results["compression"]
    assert rho_dot[interior] == pytest.approx(3 * eps * rho[interior], rel=0.05)
    assert np.abs(curl[interior]).max() < 1e-10
    # With no curl, f = |∇·v|/(|∇·v| + 1e-4c/h): 0.976 here (the c/h term keeps f finite).
    div = 3 * eps
    assert f[interior] == pytest.approx(div / (div + 1e-4 * c[0] / h[0]), rel=0.01)
    rho_dot, curl, f = results["rotation"]
    assert curl[interior] == pytest.approx(2 * omega, rel=0.05)
    assert f[interior].max() < 0.01


def test_wall_stop_lands_particles_on_it_and_counts_the_energy():
    """design §4 wall rule: a particle that would cross z = 0 in a step gets v_z = −z/Δt and
    lands on the wall; ½m(v_z² − v_z'²) is the contact energy and m(v_z' − v_z) the impulse
    (exact algebra, so to round-off); a particle that does not reach the wall is untouched."""
    from sph.wall import drift, stop_at_wall

    x = np.array([[0.1, 0.0, 0.001], [0.2, 0.0, 0.05], [0.3, 0.0, 0.0]])
    v = np.array([[0.0, 0.0, -0.01], [0.0, 0.0, -0.01], [0.002, 0.0, -0.003]])
    m = np.array([1e-3, 2e-3, 3e-3])
    dt = 0.2
    v0 = v.copy()
    removed, impulse = stop_at_wall(x, v, m, dt)
    v_new = np.array([-0.001 / dt, -0.01, 0.0])
    assert np.allclose(v[:, 2], v_new, rtol=0, atol=1e-18)
    assert removed == pytest.approx((0.5 * m * (v0[:, 2] ** 2 - v_new**2)).sum(), rel=1e-12)
    assert impulse == pytest.approx((m * (v_new - v0[:, 2])).sum(), rel=1e-12)
    drift(x, v, dt)
    assert x[0, 2] == 0.0 and x[2, 2] == 0.0 and x[2, 0] == pytest.approx(0.3 + 0.002 * dt)
    assert x[1, 2] == pytest.approx(0.05 - 0.01 * dt)


def _long_run_checks(case, out):
    """A run to 90 µs with cavitation: it ends complete, nothing crossed the wall, and the
    balance K + I + contact closes."""
    s, h = read_summary(out), read_history(out)
    assert s["status"] == "complete", s["message"]
    # Nothing below the wall at any snapshot (the run's own check would have failed it at
    # the first particle with z < 0, at any step).
    for _, vtu in read_snapshots(out):
        assert meshio.read(vtu).points[:, 2].min() >= 0.0
    # energy.total is K + I + contact in every row (the record contract, to round-off) …
    parts = h["energy.kinetic"] + h["energy.internal"] + h["energy.contact"]
    assert np.allclose(h["energy.total"], parts, rtol=1e-14, atol=0)
    # … and stays within 1 % of the initial (design §4 choice of default: energy within 1 %).
    e = h["energy.total"].to_numpy()
    assert np.abs(e / e[0] - 1).max() < 0.01
    return s, h


@pytest.mark.integration
def test_paper_case_to_90us_cavitates_without_crossing_the_wall(tmp_path):
    """The paper case to 90 µs at 1472 particles with the default dissipation: cavitated
    particles (p = 0) get no push from their images, and without the wall's kinematic rule
    they sank through it (particle below the wall at 72 µs with constant α). The rule must
    have acted (energy.contact > 0) and the balance with it must close."""
    case = load_case(PAPER)
    run(case, tmp_path / "run", quiet=True)
    s, h = _long_run_checks(case, tmp_path / "run")
    assert h["energy.contact"].iloc[-1] > 0.0
    assert h["energy.contact"].is_monotonic_increasing   # energy the wall removes is never returned


@pytest.mark.slow
@pytest.mark.parametrize("resolution", [1, 2])
@pytest.mark.parametrize("key, option", [("sph.av_switch", switch) for switch in
                                         ("none", "morris_monaghan", "balsara", "morris_monaghan_balsara")] +
                         [("sph.dissipation", "riemann"), ("sph.dissipation", "delta_sph")])
def test_every_dissipation_option_runs_the_paper_case_to_90us(tmp_path, key, option, resolution):
    """design §4.9 first criterion of the dissipation default, for every option: no failure.
    Slow (resolution 2 to 90 µs is minutes): `make test-slow`, not CI."""
    case = load_case(PAPER, {key: option, "sph.resolution": resolution})
    run(case, tmp_path / "run", quiet=True)
    _long_run_checks(case, tmp_path / "run")


def test_connected_body_leaves_out_the_spray():
    """shape.radius_body / height_body / detached_mass: a block around the axis and a droplet
    flown off beyond the kernel support. The body is the block (its largest r and z exactly),
    the droplet's share of the mass is detached, and joining them (moving the droplet within
    reach) makes it all one body."""
    from sph.body import connected_body

    dx = 0.02
    idx = np.arange(-3, 4) * dx
    block = np.array(np.meshgrid(idx, idx, np.arange(4) * dx + dx / 2, indexing="ij")).reshape(3, -1).T
    drop = np.array([[0.5, 0.0, 0.01], [0.5 + dx, 0.0, 0.01]])
    x = np.vstack([block, drop])
    n = len(x)
    h = np.full(n, 1.3 * dx)
    m = np.ones(n)
    origin, dims, cs, order = build_cells(x, 2 * h.max())
    start, index = neighbour_list(x, h, n, 2 * h.max(), origin, dims, cs, order)
    r_body, z_body, detached = connected_body(x, h, m, start, index, 2.0)
    assert r_body == pytest.approx(np.hypot(block[:, 0], block[:, 1]).max(), rel=1e-12)
    assert z_body == pytest.approx(block[:, 2].max(), rel=1e-12)
    assert detached == pytest.approx(2 / n, rel=1e-12)
    x[-2:, 0] = block[:, 0].max() + np.array([1.5, 2.5]) * dx     # within 2h of the block
    origin, dims, cs, order = build_cells(x, 2 * h.max())
    start, index = neighbour_list(x, h, n, 2 * h.max(), origin, dims, cs, order)
    assert connected_body(x, h, m, start, index, 2.0)[2] == 0.0


@pytest.mark.integration
@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="counts x86-64 mnemonics")
def test_pair_loops_compile_to_packed_arithmetic():
    """The pair passes are written so that the compiler vectorises their row loop (design §9):
    a branch or a bool store in it turns it back into one pair at a time with no error and
    no change in the results, only in speed. So check the generated code: each pass must hold
    at least sph.simd.PAIR_MULTIPLIES packed double-precision multiplies (mulpd, any SIMD
    width, which every x86-64 CPU has): the pair terms hold over 20 multiplications, the other
    loops under 10 (the scalar version of these kernels: 9 and 3)."""
    # (sph.simd compiles the passes afresh, in a child with an empty cache; --kept reads the
    # count that `jetbench compile` made of this same source, Numba, LLVM and CPU, if any.)
    out = subprocess.run([sys.executable, "-m", "sph.simd", "--kept"], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parent.parent).stdout
    lines = [line for line in out.splitlines() if line.startswith("simd ")]
    assert [line.split(":")[0] for line in lines] == ["simd momentum_rate", "simd continuity_and_heating_rates"]
    for line in lines:
        assert "pair loop vectorised" in line, line


def test_the_printed_equations_are_the_papers_and_are_refused_where_they_do_not_exist(tmp_path):
    """sph.formulation = "paper_as_printed": eq. (7) without the squares (the pressure term p/ρ
    for p/ρ²), eq. (13) without the dimension (ḣ = h∇·v, three times the corrected rate); only
    in 3D with the quadratic kernel and the artificial viscosity, which the paper printed."""
    from impact.case import CaseError
    from sph.particle_rates import smoothing_length_rate
    from sph.rates import pressure_terms
    from sph.run import run

    p, rho = np.array([0.01, -0.002]), np.array([2.4, 2.3])
    assert np.allclose(pressure_terms(p, rho, False)[0], p / rho, rtol=1e-15)
    assert np.allclose(pressure_terms(p, rho, True)[0], p / rho ** 2, rtol=1e-15)
    h, rho_dot = np.array([0.06, 0.05]), np.array([0.3, -0.1])
    assert np.allclose(smoothing_length_rate(h, rho, rho_dot, 1.0), 3.0 * smoothing_length_rate(h, rho, rho_dot),
                       rtol=1e-15)
    for change, key in (({"sph.kernel": "cubic_spline"}, "'sph.kernel'"),
                        ({"sph.dissipation": "riemann"}, "'sph.dissipation'"),
                        ({"sph.geometry": "axisymmetric"}, "'sph.formulation'")):
        case = load_case(PAPER, {"sph.formulation": "paper_as_printed", "sph.t_end": 0.1, **change})
        with pytest.raises(CaseError, match=key):
            run(case, tmp_path / key.strip("'"), quiet=True)
        assert not (tmp_path / key.strip("'") / "summary.json").exists()

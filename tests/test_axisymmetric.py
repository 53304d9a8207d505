"""The SPH in r–z (sph.geometry = "axisymmetric", design §4.8): its kernels, layouts and
rates against analytic values, and its runs against the water hammer and the conservation
laws."""
from __future__ import annotations

import math

import numpy as np
import pytest

import meshio

from impact.case import CaseError, load_case
from impact.probes import arrival_time
from impact.reading import read_history, read_snapshots, read_summary
from sph.pair_terms import PairScheme
from sph.axisymmetric import image_sources, rz_continuity_and_heating_rates, with_images
from sph.kernels import KERNEL_IDS, SUPPORT, kernel_dwdr_2d_inv, kernel_value_2d_inv
from sph.layout import build_rz_layout
from sph.neighbours import build_cells, neighbour_list
from sph.rates import NO_GRADIENT
from sph.run import run

from .conftest import PAPER, T_COMPARE

RZ = {"sph.geometry": "axisymmetric"}


@pytest.mark.parametrize("kernel", sorted(KERNEL_IDS))
def test_the_2d_kernels_integrate_to_one_and_dw_is_their_derivative(kernel):
    """∫W dA = 2π∫W q dq h² = 1 (the 2D normalisation), by Simpson's rule to 1e-8; dW/dr
    the derivative of W, by central differences to 1e-6 of its scale."""
    kid, h = KERNEL_IDS[kernel], 0.7
    q = np.linspace(0.0, SUPPORT, 20001)
    w = np.array([kernel_value_2d_inv(x, 1.0 / h, kid) for x in q])
    dq = q[1] - q[0]
    integrand = 2.0 * math.pi * q * w * h * h
    simpson = dq / 3.0 * (integrand[0] + integrand[-1] + 4 * integrand[1:-1:2].sum() + 2 * integrand[2:-1:2].sum())
    assert simpson == pytest.approx(1.0, abs=1e-8)
    for x in (0.3, 0.9, 1.5):
        eps = 1e-6
        fd = (kernel_value_2d_inv(x + eps, 1 / h, kid) - kernel_value_2d_inv(x - eps, 1 / h, kid)) / (2 * eps * h)
        assert kernel_dwdr_2d_inv(x, 1 / h, kid) == pytest.approx(fd, abs=1e-6 / h**3)


@pytest.mark.parametrize("layout, resolution", [("paper", 1), ("paper", 3), ("rings", 2), ("lattice", 2)])
def test_rz_layouts_hold_the_whole_mass_and_start_a_column_on_the_axis(layout, resolution):
    """The rings' cells tile the r–z rectangle: masses sum to ρ0πR²H and areas to R·H (to
    round-off, 1e-12); the 3D layouts' centre particles are an axis column here."""
    case = load_case(PAPER, {**RZ, "sph.layout": layout, "sph.resolution": resolution})
    lay = build_rz_layout(case)
    assert lay.mass.sum() == pytest.approx(case.rho0 * math.pi * case.radius**2 * case.height, rel=1e-12)
    assert lay.area.sum() == pytest.approx(case.radius * case.height, rel=1e-12)
    assert (lay.position[:, 1] == 0.0).all() and (lay.position[:, 0] == 0.0).sum() == lay.layer.max() + 1
    if layout == "paper" and resolution == 1:
        assert lay.n == 96     # the paper's 16 layers x its 6 ring radii


def _rates_of(x, v, area, rho, h, n, kernel="quadratic"):
    """ρ̇ and the hoop rate of particles x with velocities v (images made here)."""
    reach = SUPPORT * h.max()
    src, kind, n_axis = image_sources(x, reach)
    m = 2 * math.pi * rho * area * np.maximum(x[:, 0], 1e-300)     # r̃ = r (off the axis)
    r_mass = m / (2 * math.pi * rho * area)
    zeros = np.zeros(n)
    xg, vg, ag, rmg, rhog, cg, hg, alpha, beta = with_images(src, kind, x, v, (area, r_mass, rho, zeros + 1.0, h,
                                                                              zeros, zeros))
    origin, dims, cell_start, order = build_cells(xg, reach)
    start, index = neighbour_list(xg, hg, n, reach, origin, dims, cell_start, order)
    rho_dot, _, hoop, _, _, _ = rz_continuity_and_heating_rates(xg, vg, ag, rmg, rhog, rhog, cg, hg, alpha, beta, n,
                                                                n_axis, start, index,
                                                                PairScheme(kernel_id=KERNEL_IDS[kernel], n_chunks=1),
                                                                NO_GRADIENT)
    return rho_dot, hoop, (xg, ag, hg, start, index)


@pytest.mark.parametrize("kernel", sorted(KERNEL_IDS))
def test_a_uniformly_expanding_cylinder_has_the_exact_density_rate(kernel):
    """v_r = a·r, v_z = 0: ∇·v = 2a, so ρ̇ = −2aρ. On a lattice (spacing Δ, h = 1.3Δ as the
    case's, the axis column at r = 0), 2h inside its edges: D = −a·M_rr with M_rr the
    lattice's first moment Σ_J A_J (r_J − r_I)²(−W'/|x_IJ|), and H = a exactly off the axis
    (H = a·M_rr on it), so the relative error of ρ̇ is (M_rr − 1)/2 off the axis and M_rr − 1
    on it (the bound within 2h of the axis); the hoop terms and the axis images add nothing
    (1e-9). M_rr is computed here from the positions with each kernel's derivative (itself
    checked against the kernel's value above): the axis images complete the supports within
    2h of the axis, so it is the interior's value there too.

    So the error of ρ̇ away from the axis is the kernel's lattice error, the same in 3D, not the
    r–z terms'. At h = 1.3Δ the cubic spline's M_rr = 1.0105 gives 0.53 %, within the 1 %
    asked; the paper's quadratic kernel's M_rr = 1.0205 gives 1.03 %, and the Wendland C2's
    0.9739 gives −1.3 %. (The moments are the lattice sums of this test, each kernel's own.)"""
    d, a, rho0 = 0.01, 0.3, 2.5
    nr, nz = 30, 40
    r, z = np.meshgrid(np.arange(nr) * d, (np.arange(nz) + 0.5) * d, indexing="ij")
    x = np.column_stack([r.ravel(), np.zeros(r.size), z.ravel() + 1.0])    # far from the wall
    n = len(x)
    v = np.column_stack([a * x[:, 0], np.zeros(n), np.zeros(n)])
    area, rho, h = np.full(n, d * d), np.full(n, rho0), np.full(n, 1.3 * d)
    rho_dot, hoop, (xg, ag, hg, start, index) = _rates_of(x, v, area, rho, h, n, kernel)
    rel = rho_dot / (-2 * a * rho0) - 1
    zc = x[:, 2] - 1.0
    inside = (zc > 2.6 * d) & (zc < nz * d - 2.6 * d) & (x[:, 0] < (nr - 1) * d - 2.6 * d)
    # M_rr = Σ_J A_J (r_J − r_I) ∂W/∂r_I·(−1), from the pairs (both directions) of the list.
    m_rr = np.zeros(n)
    kid, hinv = KERNEL_IDS[kernel], 1.0 / h[0]
    for i in range(n):
        for s in range(start[i], start[i + 1]):
            j = index[s]
            dr, dz = xg[i, 0] - xg[j, 0], xg[i, 2] - xg[j, 2]
            q = math.hypot(dr, dz) * hinv
            if 0 < q < SUPPORT:
                dwdr = kernel_dwdr_2d_inv(q, hinv, kid)
                m_rr[i] -= ag[j] * dr * dr / (q * h[0]) * dwdr
                if j < n:
                    m_rr[j] -= ag[i] * dr * dr / (q * h[0]) * dwdr
    on_axis = x[:, 0] == 0.0
    predicted = np.where(on_axis, m_rr - 1.0, 0.5 * (m_rr - 1.0))
    assert np.abs(rel[inside] - predicted[inside]).max() < 1e-9
    # The images complete the supports at the axis: its M_rr is the interior's.
    assert np.ptp(m_rr[inside]) < 1e-9
    if kernel == "cubic_spline":     # the 1 % away from the axis, met where the kernel's moment allows
        assert np.abs(rel[inside & ~on_axis]).max() < 0.01


@pytest.fixture(scope="module")
def rz_paper_runs(tmp_path_factory):
    """The paper case in r–z over the comparison window at resolutions 1 and 2 (about 3 s)."""
    out = {}
    for k in (1, 2):
        case = load_case(PAPER, {**RZ, "sph.layout": "paper", "sph.resolution": k, "sph.t_end": T_COMPARE,
                                 "sph.history_every": 1, "sph.snapshots": [0.0, 5.0, T_COMPARE]})
        d = tmp_path_factory.mktemp(f"rz{k}") / "run"
        run(case, d, quiet=True)
        out[k] = (case, d)
    return out


def test_rz_paper_case_conserves_mass_and_energy_and_the_axial_momentum_balances_the_wall(rz_paper_runs):
    """Mass is exact (fixed ring masses, 1e-12); the energy error stays within 0.1 % to
    10.95 µs (the issue's bound; the pressure work matches the density's rate term by term,
    design §4.8); the change of Σ m v_z equals the wall's impulse ∫ wall.force dt (every
    step in the history, trapezoid: 1 % covers its O(Δt) error over the impact's jump)."""
    for k, (case, d) in rz_paper_runs.items():
        s = read_summary(d)
        assert s["status"] == "complete" and s["geometry"] == "axisymmetric"
        assert s["mass_total"] == pytest.approx(case.rho0 * math.pi * case.radius**2 * case.height, rel=1e-12)
        assert abs(s["energy_relative_error"]) < 1e-3, k
        h = read_history(d)
        snaps = [meshio.read(path) for _, path in read_snapshots(d)]
        first, last = snaps[0], snaps[-1]
        pz0 = (first.point_data["mass"] * first.point_data["velocity"][:, 2]).sum()
        pz1 = (last.point_data["mass"] * last.point_data["velocity"][:, 2]).sum()
        impulse = np.trapezoid(h["wall.force"], h["t"])
        assert pz1 - pz0 == pytest.approx(impulse, rel=0.01), k


def test_no_particle_crosses_the_axis_and_the_axis_column_stays_on_it(rz_paper_runs):
    """Snapshots list (r, 0, z): every r ≥ 0, and the particles that start at r = 0 have r = 0
    and v_r = 0 exactly at every snapshot (they are held, as the FEM's axis nodes)."""
    for k, (case, d) in rz_paper_runs.items():
        snaps = [meshio.read(path) for _, path in read_snapshots(d)]
        on_axis = snaps[0].points[:, 0] == 0.0
        assert on_axis.sum() == 16 * k
        for snap in snaps:
            assert (snap.points[:, 0] >= 0.0).all()
            assert (snap.points[on_axis, 0] == 0.0).all() and (snap.point_data["velocity"][on_axis, 0] == 0.0).all()


@pytest.mark.integration      # 22,016 rings to 1.4 µs: about 14 s
def test_rz_uniaxial_strain_gives_the_water_hammer_state(tmp_path):
    """A column inside a frictionless outer wall (sph.uniaxial_strain: v_r = 0): a 1D shock.
    At resolution 16 of the paper layout (22016 rings, about 10 s) the plateau behind it is
    ρ0·Us·u within 2 % and its speed Us within 1 % (the mean from the wall to two probes,
    z0/t_arrival). The default's shock speed converges from below: −10.3 / −4.1 / −3.1 / −1.7 /
    −0.4 % at layer 8 over resolutions 1 / 2 / 4 / 8 / 16, so 1 % needs the finest level."""
    case = load_case(PAPER, {**RZ, "sph.layout": "paper", "sph.resolution": 16, "sph.t_end": 1.4,
                             "sph.uniaxial_strain": True})
    s = run(case, tmp_path / "run", quiet=True)
    assert s["status"] == "complete"
    h = read_history(tmp_path / "run")
    Us, p_h = case.shock_speed(), case.water_hammer_pressure()
    for probe in ("p21_L1", "p2_L8"):
        z = s["probes"][probe]["z0"]
        window = (h["t"] > z / Us + 0.25) & (h["t"] < 1.3)
        assert h.loc[window, f"{probe}.p"].mean() == pytest.approx(p_h, rel=0.02), probe
    for probe in ("p2_L8", "p2_L12"):
        z = s["probes"][probe]["z0"]
        assert z / arrival_time(h["t"], h[f"{probe}.p"], z, Us) == pytest.approx(Us, rel=0.01), probe


def test_what_the_rz_method_does_not_offer_is_refused_naming_the_key():
    with pytest.raises(CaseError, match="sph.density"):
        run(load_case(PAPER, {**RZ, "sph.density": "summation", "sph.t_end": 0.1}), "/nonexistent/x", quiet=True)
    with pytest.raises(CaseError, match="sph.uniaxial_strain"):
        run(load_case(PAPER, {"sph.uniaxial_strain": True, "sph.t_end": 0.1}), "/nonexistent/x", quiet=True)


def test_an_rz_record_keeps_the_record_contract_and_reads_as_any_sph_record(rz_paper_runs):
    """The r–z record is the SPH record (impact/contract.py: the same history columns, the
    probes' ring columns, snapshots): the contract check finds nothing, and comparisons/
    loads it as an SPH run, labelled with its geometry."""
    from comparisons.vv.runs import load_run
    from impact.record_check import check_record

    for k, (case, d) in rz_paper_runs.items():
        assert check_record(d) == []
        run_ = load_run(d, "sph")
        assert run_.method == "sph" and run_.label.startswith(f"SPH r-z res {k} (")
        h = run_.history
        # One tracer per probe: the ring mean is the point's value (axisymmetry), exactly.
        assert (h["p8.ring.ur"] == h["p8.ur"]).all() and (h["p8.ring.vr"] == h["p8.vr"]).all()


def test_the_h_bound_follows_a_ring_outward_and_still_catches_a_density_blow_up():
    """h ∝ √A and A = m/(2πρr̃) (design §4.8): a ring that moves from r̃0 to 200 r̃0 at the
    initial density has its h shrink by √200 ≈ 14, kinematics rather than a blow-up, so the bound
    [0.1, 10] is taken against h0·√(r̃0/r̃). Then h/h_ref = √(ρ0/ρ): the same ring expanded
    to ρ0/200 (h/h_ref = √200 ≈ 14 > 10) is still a blow-up."""
    from sph.diagnose import diagnose, ring_reference_h

    n, h0, rho0 = 3, 0.01, 2.5
    x = np.zeros((n, 3)) + 0.1
    v = np.zeros((n, 3))
    r0 = np.full(n, 0.01)
    r_now = np.array([0.01, 2.0, 2.0])                 # rings 1 and 2 moved out 200 times
    rho = np.array([rho0, rho0, rho0 / 200.0])
    # h as the Lagrangian area gives it: h0·√(A/A0), A ∝ 1/(ρ r̃).
    h = h0 * np.sqrt(rho0 * r0 / (rho * r_now))
    e, ids = np.zeros(n), np.arange(n)
    h_ref = ring_reference_h(h0, r0, ids, r_now)
    assert diagnose(x[:2], v[:2], rho[:2], e[:2], h[:2], h_ref[:2], 1.0, ids[:2]) is None
    # The 3D bound (h0 for every particle) would have stopped the ring at constant density.
    assert diagnose(x[:2], v[:2], rho[:2], e[:2], h[:2], h0, 1.0, ids[:2]).startswith("h outside [0.1, 10] x h0")
    assert diagnose(x, v, rho, e, h, h_ref, 1.0, ids, "h0·√(r̃0/r̃)").startswith(
        "h outside [0.1, 10] x h0·√(r̃0/r̃) = 0.0007071 cm at t = 1 us: particle 2")


def test_every_snapshot_has_the_axis_along_z_so_the_methods_overlay(rz_paper_runs, paper_run_res1, fem_paper_run):
    """Issue 41, 5: the FEM wrote (r, z) into (x, y), so loaded beside the 3D SPH in ParaView
    its mesh lay flat across the cylinder. Every snapshot now has r along x and the axis along
    z (design §3). Read with meshio at t = 0: the FEM mesh and the r–z particles lie in the
    meridian plane y = 0 with x ≥ 0, and their z and x ranges are the 3D particles' within a
    particle spacing (a particle sits half a spacing inside the surface, a mesh node on it)."""
    import meshio

    def first(d):
        return meshio.read(read_snapshots(d)[0][1])

    case, rz = rz_paper_runs[1]
    sph3d, fem, rz0 = first(paper_run_res1[1]), first(fem_paper_run[1]), first(rz)
    spacing = read_summary(paper_run_res1[1])["spacing"]
    lo3, hi3 = sph3d.points.min(axis=0), sph3d.points.max(axis=0)
    assert lo3[0] < -0.9 * case.radius and lo3[2] > 0.0 and hi3[2] < case.height      # 3D: the cylinder itself
    for mesh, what in ((fem, "FEM"), (rz0, "r–z SPH")):
        lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
        assert lo[1] == hi[1] == 0.0 and lo[0] >= 0.0, what                           # the meridian plane
        assert abs(hi[0] - hi3[0]) <= spacing and abs(hi[2] - hi3[2]) <= spacing, what
        assert abs(lo[2] - lo3[2]) <= spacing, what
        assert np.all(mesh.point_data["velocity"][:, 1] == 0.0)                      # v_θ: none
        assert mesh.point_data["velocity"][:, 2].mean() < 0.0, what                   # towards the wall, along z

"""The axisymmetric FEM reference (design §5) against exact facts and the design §7 anchors."""
import math

import numpy as np
import pytest

from impact.case import load_case
from impact.probes import arrival_time, plateau_pressure
from impact.reading import read_history, read_summary
from reference_fem.mesh import build_mesh
from reference_fem.operators import element_geometry, strain_rates
from reference_fem.run import run

from .conftest import PAPER, scale_time_step, start_from_nodes


def test_lumped_mass_is_the_cylinder_mass(paper_case):
    mesh = build_mesh(paper_case)
    # 2×2 Gauss integrates 2πr·N_a·N_b exactly on the rectangles: round-off only.
    assert mesh.lumped_mass.sum() == pytest.approx(2.5 * math.pi * 0.24**2 * 0.75, rel=1e-12)
    assert mesh.n_elements == 24 * 75


def _distorted_mesh(case, seed=3):
    mesh = build_mesh(case)
    x = mesh.nodes.copy()
    rng = np.random.default_rng(seed)
    interior = (x[:, 0] > 1e-9) & (x[:, 0] < case.radius - 1e-9) & (x[:, 1] > 1e-9) & (x[:, 1] < case.height - 1e-9)
    x[interior] += rng.uniform(-0.25, 0.25, (interior.sum(), 2)) * np.array(mesh.element_size)
    return mesh, x


def test_patch_test_linear_velocity_gives_exact_rates(paper_case):
    mesh, x = _distorted_mesh(paper_case)
    vol, dvdx, b, area, r_c, length, jac = element_geometry(x, mesh.elements)
    assert (jac > 0).all()
    a, bb, c, d = 0.3, -0.2, 0.15, 0.05
    v = np.column_stack([a * x[:, 0] + bb * x[:, 1], c * x[:, 0] + d * x[:, 1]])
    rates = strain_rates(v, mesh.elements, b, r_c)
    z_c = x[mesh.elements, 1].mean(axis=1)
    # Uniform-gradient derivatives reproduce linear fields exactly (round-off, 1e-12);
    # ε̇θθ = v_r/r at the centroid (r_c, z_c), where v_r is the mean of the nodal values.
    assert np.allclose(rates[:, 0], a, atol=1e-12)
    assert np.allclose(rates[:, 1], d, atol=1e-12)
    assert np.allclose(rates[:, 2], 0.5 * (bb + c), atol=1e-12)
    assert np.allclose(rates[:, 3], (a * r_c + bb * z_c) / r_c, rtol=1e-12)


def test_volume_and_its_gradient(paper_case):
    mesh, x = _distorted_mesh(paper_case)
    conn = mesh.elements
    vol0, *_ = element_geometry(mesh.nodes, conn)
    r, z = mesh.nodes[conn, 0], mesh.nodes[conn, 1]
    # Pappus on the undistorted rectangles: V = π(r2² − r1²)(z2 − z1), exactly.
    exact = math.pi * (r.max(1)**2 - r.min(1)**2) * (z.max(1) - z.min(1))
    assert np.allclose(vol0, exact, rtol=1e-12)
    vol, dvdx, *_ = element_geometry(x, conn)
    # ∂V/∂x_a against central differences (V is cubic in the coordinates: the error is
    # O(δ²) ≈ 1e-16 relative, so 1e-8 is round-off).
    e, a, k, d = 100, 2, 0, 1e-7
    xp, xm = x.copy(), x.copy()
    xp[conn[e, a], k] += d
    xm[conn[e, a], k] -= d
    fd = (element_geometry(xp, conn)[0][e] - element_geometry(xm, conn)[0][e]) / (2 * d)
    assert dvdx[e, a, k] == pytest.approx(fd, rel=1e-8)


def test_time_step_length_is_area_over_the_longest_side(paper_case):
    """l = A / max_a |side_a| (LS-DYNA's shell length), equal to the bit to the four-hypot
    formula: the kernel calls hypot only for sides that can be the longest, and a bit's
    difference here is amplified by the ALE runs (see element_geometry). Checked on the
    squares and rectangles of the initial mesh (two or four sides tie) and on a distorted one."""
    mesh, distorted = _distorted_mesh(paper_case)
    conn = mesh.elements
    for x in (mesh.nodes, distorted):
        _, _, _, area, _, length, _ = element_geometry(x, conn)
        r, z = x[conn, 0], x[conn, 1]
        # np.hypot is the C library's hypot, which the compiled math.hypot calls too
        # (CPython's math.hypot has an algorithm of its own, and may differ in the last bit).
        sides = np.hypot(np.roll(r, -1, axis=1) - r, np.roll(z, -1, axis=1) - z)
        assert np.array_equal(length, area / sides.max(axis=1))


def test_body_measures_follow_erosion_as_it_happens():
    """shape.radius_body / detached_mass (design §5): the live elements face-connected to the
    axis. The connected set is labelled again only when `alive` changes (it changes in place,
    as erosion does): a stale set would keep the first answer below."""
    from reference_fem.grid import BodyTable, body_extent as _body
    nr, nz = 4, 3                                  # element (i, j) = i·nz + j, i = 0 on the axis
    x = np.array([(i, j) for i in range(nr + 1) for j in range(nz + 1)], dtype=float)
    conn = np.array([[i * (nz + 1) + j, (i + 1) * (nz + 1) + j, (i + 1) * (nz + 1) + j + 1, i * (nz + 1) + j + 1]
                     for i in range(nr) for j in range(nz)])
    m_el = np.ones(nr * nz)
    alive = np.ones(nr * nz, dtype=np.bool_)
    table = BodyTable()
    alive[2 * nz:3 * nz] = False                   # column 2 eroded: column 3 is cut off
    assert _body(x, alive, nr, nz, conn, m_el, table) == (2.0, 3.0, 0.5)
    alive[1 * nz:2 * nz] = False                   # then column 1: the body is column 0 alone
    assert _body(x, alive, nr, nz, conn, m_el, table) == (1.0, 3.0, 0.75)
    alive[:nz] = False                             # nothing live touches the axis
    r, z, detached = _body(x, alive, nr, nz, conn, m_el, table)
    assert math.isnan(r) and math.isnan(z) and detached == 1.0


def test_uniaxial_strain_shock_matches_rankine_hugoniot(tmp_path, paper_case):
    """v_r held at 0: a 1D shock. Its pressure is ρ0·Us·u and its speed Us (design §7)."""
    case = load_case(PAPER, {"fem.t_end": 1.4, "fem.uniaxial_strain": True})
    run(case, tmp_path / "run", quiet=True)
    h = read_history(tmp_path / "run")
    s = read_summary(tmp_path / "run")
    assert s["status"] == "complete"
    Us, p_h = case.shock_speed(), case.water_hammer_pressure()
    # Behind the shock the state is uniform: mean over a window after the front passed.
    for probe in ("p21_L1", "p2_L8"):
        z = s["probes"][probe]["z0"]
        window = (h["t"] > z / Us + 0.15) & (h["t"] < 1.3)
        # 2 %: the Q1/Q2 viscosity rounds the front (a few elements wide) but not the jump behind it.
        assert h.loc[window, f"{probe}.p"].mean() == pytest.approx(p_h, rel=0.02)
    # Shock speed: the mean from the wall (t = 0) to each probe, z0/t_arrival, in the
    # material frame (a Lagrangian probe is met at t = z0/Us).
    for probe in ("p2_L8", "p2_L12"):
        z = s["probes"][probe]["z0"]
        assert z / arrival_time(h["t"], h[f"{probe}.p"], z, Us) == pytest.approx(Us, rel=0.02)


def test_paper_case_conservation(fem_paper_run):
    case, out = fem_paper_run
    s, h = read_summary(out), read_history(out)
    assert s["status"] == "complete", s["message"]
    assert s["mass_total"] == pytest.approx(case.rho0 * math.pi * case.radius**2 * case.height, rel=1e-12)
    e = h["energy.total"].to_numpy()
    # The balance K + I + hourglass + contact (the work the kinematic wall removes) is
    # closed by the scheme up to O(Δt²) terms; 1 % as the fem.energy gate (tolerances.toml).
    assert np.abs(e / e[0] - 1).max() < 0.01
    # Hourglass control must stay a small correction: below 10 % of internal energy.
    assert (h["energy.hourglass"] < 0.1 * h["energy.internal"]).iloc[10:].all()


def test_paper_case_plateau_and_arrivals(fem_paper_run):
    case, out = fem_paper_run
    s, h = read_summary(out), read_history(out)
    plateau = plateau_pressure(h["t"], h["p1.p"], case.radius, case["material.eos.C"])
    # design §7: the FEM resolves the front (0.01 cm ≈ 0.02 µs of travel): within 5 %.
    assert plateau == pytest.approx(case.water_hammer_pressure(), rel=0.05)
    for probe in ("p2_L8", "p2_L12"):
        z = s["probes"][probe]["z0"]
        assert arrival_time(h["t"], h[f"{probe}.p"], z, case.shock_speed()) == pytest.approx(z / case.shock_speed(), rel=0.05)


def test_inverted_mesh_stops_cleanly_with_records(tmp_path, paper_case, monkeypatch):
    mesh = build_mesh(paper_case)
    x = mesh.nodes.copy()
    e = mesh.elements[500]
    # Push one node of element 500 through the opposite corner: a negative Jacobian.
    x[e[0]] = x[e[2]] + (x[e[2]] - x[e[0]])
    case = load_case(PAPER, {"fem.t_end": 1.0})
    start_from_nodes(monkeypatch, x)
    s = run(case, tmp_path / "run", quiet=True)
    assert s["status"] == "element_inverted"
    summary = read_summary(tmp_path / "run")
    assert summary["status"] == "element_inverted" and "inverted at t = 0" in summary["message"]
    assert "element" in summary["message"]
    assert len(read_history(tmp_path / "run")) >= 1


def test_oversized_time_step_is_caught(tmp_path, monkeypatch):
    case = load_case(PAPER, {"fem.t_end": 2.0})
    scale_time_step(monkeypatch, "fem", 4.0)
    s = run(case, tmp_path / "run", quiet=True)
    # Four times the stable step: the explicit scheme diverges; the run must end as an
    # inversion or a diagnosed failure, with a readable record, never as "complete".
    assert s["status"] in ("element_inverted", "failed")
    assert read_summary(tmp_path / "run")["status"] == s["status"]


@pytest.mark.parametrize("validity", ["corners", "centroid"])
def test_element_validity_is_judged_as_declared(tmp_path, paper_case, validity, monkeypatch):
    """design §5 fem.validity: a dart-shaped element (one reflex corner, negative Jacobian
    there, positive one-point volume) is invalid by its corners and valid by its centroid,
    as in LS-DYNA's default one-point solid; the record says which rule was used."""
    from reference_fem.operators import element_geometry

    mesh = build_mesh(paper_case)
    nz = mesh.shape[1]
    x = mesh.nodes.copy()
    x[6 * (nz + 1) + 6] -= 0.6 * mesh.element_size[0]      # past the diagonal of element (5, 5)
    volume, *_, min_jac = element_geometry(x, mesh.elements)
    assert min_jac.min() < 0.0 < volume.min()                # the premise of the test
    case = load_case(PAPER, {"fem.t_end": 0.05, "fem.validity": validity})
    start_from_nodes(monkeypatch, x)
    s = run(case, tmp_path / "run", quiet=True)
    summary = read_summary(tmp_path / "run")
    assert summary["validity"] == validity
    if validity == "corners":
        assert s["status"] == "element_inverted" and "corner Jacobian" in s["message"]
    else:
        assert s["status"] == "complete", s["message"]


@pytest.mark.integration
def test_ale_carries_the_paper_mesh_past_its_lagrangian_inversion(tmp_path):
    """fem.mode = ale on the paper mesh: where the Lagrangian mesh inverts (19.3 µs with
    cavitation) the rezoned one goes on; the remap conserves mass (1e-12, design §5: fluxes
    between elements only) and the balance K + I + hourglass + contact + remap stays within
    1 % (the FEM energy gate)."""
    case = load_case(PAPER, {"fem.t_end": 22.0, "fem.mode": "ale"})
    s = run(case, tmp_path / "run", quiet=True)
    assert s["status"] == "complete", s["message"]
    assert s["rezones"] > 0 and s["mode"] == "ale"
    exact = case.rho0 * np.pi * case.radius**2 * case.height
    assert s["mass_total"] == pytest.approx(exact, rel=1e-12)
    h = read_history(tmp_path / "run")
    e = h["energy.total"].to_numpy()
    assert np.abs(e / e[0] - 1).max() < 0.01


def test_ale_uniaxial_strain_keeps_the_hugoniot_state(tmp_path):
    """Uniaxial strain in ALE mode, rezoned while the shock crosses the mesh (a Δt trigger
    of 0.995 fires as soon as the compressed elements shorten the step): the remap across
    the front keeps the plateau at ρ0·Us·u within 2 % (the Lagrangian test's limit), the
    energy balance within 1 %, and the wall's nodes on the wall."""
    case = load_case(PAPER, {"fem.t_end": 1.4, "fem.uniaxial_strain": True, "fem.mode": "ale",
                             "fem.ale_dt_ratio": 0.995, "fem.ale_check_every": 5})
    s = run(case, tmp_path / "run", quiet=True)
    assert s["status"] == "complete" and s["rezones"] >= 1
    h = read_history(tmp_path / "run")
    Us, p_h = case.shock_speed(), case.water_hammer_pressure()
    for probe in ("p21_L1", "p2_L8"):
        z = s["probes"][probe]["z0"]
        window = (h["t"] > z / Us + 0.15) & (h["t"] < 1.3)
        assert h.loc[window, f"{probe}.p"].mean() == pytest.approx(p_h, rel=0.02)
    e = h["energy.total"].to_numpy()
    assert np.abs(e / e[0] - 1).max() < 0.01


def _ale_to_90us(tmp_path, element_size):
    case = load_case(PAPER, {"fem.mode": "ale", "fem.element_size": element_size})
    s = run(case, tmp_path / "run", quiet=True)
    return case, s, read_history(tmp_path / "run")


def _check_ale_record_to_90us(case, s, h, run_dir):
    """What an ALE run to 90 µs must keep: status complete at t_end;
    energy.total the sum of its parts (the record contract, to round-off) and within 2 % of
    its start at every row (the ALE acceptance limit); the mass exact to 1e-12 (erosion keeps
    an eroded element's mass on its nodes, the remap moves mass between elements only); the
    eroded mass within fem.ale_max_eroded_mass and reported as detached; and an eroded
    element carries no pressure in the snapshots."""
    assert s["status"] == "complete", s["message"]
    assert s["t_reached"] == pytest.approx(case["fem.t_end"], abs=1e-9)
    parts = sum(h[f"energy.{k}"] for k in ("kinetic", "internal", "hourglass", "contact", "remap", "eroded"))
    assert np.allclose(h["energy.total"], parts, rtol=1e-12, atol=0)
    e = h["energy.total"].to_numpy()
    assert np.abs(e / e[0] - 1).max() < 0.02
    exact = case.rho0 * np.pi * case.radius**2 * case.height
    assert s["mass_total"] == pytest.approx(exact, rel=1e-12)
    assert 0.0 <= s["eroded_mass_fraction"] <= case["fem.ale_max_eroded_mass"]
    assert h["shape.detached_mass"].iloc[-1] >= s["eroded_mass_fraction"] - 1e-12
    assert (h["shape.radius_body"] <= h["shape.radius"] + 1e-12).all()
    import meshio
    last = meshio.read(sorted((run_dir / "snapshots").glob("*.vtu"))[-1])
    eroded = last.cell_data["eroded"][0] > 0
    assert (last.cell_data["pressure"][0][eroded] == 0.0).all()


@pytest.mark.integration
def test_ale_carries_a_coarse_paper_case_to_90us(tmp_path):
    """The CI form of the ALE acceptance test: the 0.04 cm mesh (114 elements, about 20 s),
    which erodes part of its sheet, to 90 µs."""
    case, s, h = _ale_to_90us(tmp_path, 0.04)
    _check_ale_record_to_90us(case, s, h, tmp_path / "run")
    assert s["eroded_elements"] > 0       # this mesh does erode: the bookkeeping is exercised


@pytest.mark.slow
def test_ale_carries_the_paper_mesh_to_90us(tmp_path):
    """Issue acceptance: the paper case on its own mesh (0.01 cm), ALE, to 90 µs with the
    energy balance within 2 % (about 4 minutes on 2 cores)."""
    case, s, h = _ale_to_90us(tmp_path, 0.01)
    _check_ale_record_to_90us(case, s, h, tmp_path / "run")

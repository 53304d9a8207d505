"""The SPH's probes as passive tracers at the case's material points (sph/tracers.py)."""
import numpy as np
import pytest

from impact.case import load_case
from impact.reading import read_history, read_summary
from sph.kernels import KERNEL_IDS, SUPPORT
from sph.tracers import advance_tracers, initial_tracers, interpolate_at_tracers, tracer_candidates

from .conftest import PAPER


def _cloud(n=400, seed=3):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, (n, 3))
    m = rng.uniform(0.5, 1.5, n)
    rho = rng.uniform(2.0, 3.0, n)
    h = rng.uniform(0.08, 0.12, n)
    return x, m, rho, h


@pytest.mark.parametrize("kernel", sorted(KERNEL_IDS))
def test_shepard_interpolation_of_a_constant_field_is_exact(kernel):
    """Σ V W f / Σ V W is f for a constant f, whatever the particles' masses, densities and
    smoothing lengths (round-off: 1e-14 relative)."""
    x, m, rho, h = _cloud()
    xt = np.array([[0.5, 0.5, 0.5], [0.02, 0.3, 0.9], [0.7, 0.1, 0.05]])
    start, index = tracer_candidates(xt, x, SUPPORT * h.max())
    v = np.tile([0.3, -0.2, 0.1], (len(x), 1))
    p = np.full(len(x), 7.0)
    out = interpolate_at_tracers(xt, start, index, x, v, m, rho, p, h, KERNEL_IDS[kernel])
    assert np.allclose(out[:, :3], [0.3, -0.2, 0.1], rtol=1e-14, atol=0)
    assert np.allclose(out[:, 3], 7.0, rtol=1e-14)
    # The weights are non-negative: an interpolate lies within the values it averages.
    assert ((out[:, 4] >= rho.min()) & (out[:, 4] <= rho.max())).all()


def test_the_candidate_list_holds_every_particle_within_reach():
    """Against a direct numpy search: the same set of particles for every tracer."""
    x, *_ = _cloud()
    xt = np.random.default_rng(5).uniform(0, 1, (20, 3))
    start, index = tracer_candidates(xt, x, 0.15)
    for t in range(len(xt)):
        want = set(np.flatnonzero(np.linalg.norm(x - xt[t], axis=1) < 0.15))
        assert set(index[start[t]:start[t + 1]]) == want


def test_a_tracer_far_from_every_particle_is_lost_not_invented():
    """No particle within reach: NaN (the comparisons refuse it), and the tracer stays put."""
    x, m, rho, h = _cloud()
    xt = np.array([[5.0, 5.0, 5.0]])
    start, index = tracer_candidates(xt, x, 0.2)
    out = interpolate_at_tracers(xt, start, index, x, np.ones((len(x), 3)), m, rho, rho, h, 0)
    assert np.isnan(out).all()
    advance_tracers(xt, out[:, :3], 0.1)
    assert (xt == 5.0).all()


def test_tracers_move_with_a_uniform_translation_and_never_cross_the_wall():
    xt = np.array([[0.1, 0.0, 0.5], [0.2, 0.1, 0.01]])
    advance_tracers(xt, np.array([[0.01, 0.0, -0.02], [0.01, 0.0, -0.02]]), 1.0)
    assert xt[0].tolist() == pytest.approx([0.11, 0.0, 0.48], abs=1e-15)
    assert xt[1, 2] == 0.0                        # stopped at z = 0, as a particle is


def test_every_probe_is_the_cases_material_point_at_every_level(tmp_path):
    """Whatever the layout and resolution, the record's probes start at the case's (r0, z0)
    within 1e-4 cm (they are the points themselves), and u_r is 0 there at t = 0; the old
    nearest particle was up to 0.012 cm away (p8 at resolution 2: (0.0914, 0.0117))."""
    from sph.run import run

    case0 = load_case(PAPER)
    want = {p.name: (p.r, p.z) for p in case0.probes}
    for layout, k in (("paper", 2), ("lattice", 1)):
        out = tmp_path / f"{layout}{k}"
        run(load_case(PAPER, {"sph.layout": layout, "sph.resolution": k, "sph.t_end": 0.05}), out, quiet=True)
        s = read_summary(out)
        for name, (r, z) in want.items():
            got = s["probes"][name]
            assert abs(got["r0"] - r) < 1e-4 and abs(got["z0"] - z) < 1e-4, (layout, k, name, got)
            assert "passive tracer" in got["measured_by"]
        h = read_history(out, s)
        assert np.allclose(h[[f"{n}.ur" for n in want]].iloc[0], 0.0, atol=1e-15)
    x0, first = initial_tracers(case0.probes)
    assert len(first) == len(case0.probes) + 1

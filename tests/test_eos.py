"""Mie–Grüneisen EOS (design §1, §2 correction 4)."""
import pytest

from impact.eos import eos_parameters, gruneisen_pressure, gruneisen_sound_speed, hugoniot_state

RHO0, C, S1, G0, A = 2.5, 0.5386, 1.339, 1.97, 0.48
PAR = eos_parameters(RHO0, C, S1, 0.0, 0.0, G0, A)


@pytest.mark.parametrize("u_ms", [50, 100, 200, 500, 1000])
def test_pressure_lies_on_the_hugoniot(u_ms):
    u = u_ms * 1e-4  # m/s → cm/µs
    Us, rho, E, p_h = hugoniot_state(RHO0, C, S1, u)
    # With the squared denominator the LS-DYNA form reproduces the linear Us–up Hugoniot
    # exactly; 1e-10 allows only round-off.
    assert gruneisen_pressure(rho, E, PAR) == pytest.approx(p_h, rel=1e-10)


def test_unsquared_denominator_is_low():
    # design §2.4: the paper's unsquared form is ~0.6 % low at 100 m/s.
    u = 0.01
    Us, rho, E, p_h = hugoniot_state(RHO0, C, S1, u)
    mu = rho / RHO0 - 1
    unsquared = RHO0 * C**2 * mu * (1 + (1 - G0 / 2) * mu - A / 2 * mu**2) / (1 - (S1 - 1) * mu) + (G0 + A * mu) * E
    assert 0.004 < 1 - unsquared / p_h < 0.008


def test_expansion_branch_and_continuity_at_reference_density():
    E = 1e-4
    # Eq. (15) below ρ0: p = ρ0C²μ + (γ0 + aμ)E, and both branches meet at μ = 0.
    for rho in [2.0, 2.3, 2.49]:
        mu = rho / RHO0 - 1
        assert gruneisen_pressure(rho, E, PAR) == pytest.approx(RHO0 * C**2 * mu + (G0 + A * mu) * E, rel=1e-12)
    d = 1e-9
    assert gruneisen_pressure(RHO0 + d, E, PAR) == pytest.approx(gruneisen_pressure(RHO0 - d, E, PAR), abs=1e-8)
    # ∂p/∂μ|E by central differences equals ρ0C² + aE on the expansion branch.
    mu, dmu = -0.05, 1e-6
    fd = (gruneisen_pressure(RHO0 * (1 + mu + dmu), E, PAR) - gruneisen_pressure(RHO0 * (1 + mu - dmu), E, PAR)) / (2 * dmu)
    assert fd == pytest.approx(RHO0 * C**2 + A * E, rel=1e-7)


@pytest.mark.parametrize("rho", [2.2, 2.45, 2.5, 2.6, 3.0])
def test_sound_speed_matches_isentropic_finite_difference(rho):
    E = 2e-4
    p = gruneisen_pressure(rho, E, PAR)
    d = 1e-6
    # Along an isentrope de = p/ρ² dρ, i.e. dE = ρ0·p/ρ² dρ (E per initial volume).
    dE = RHO0 * p / rho**2 * d
    c2_fd = (gruneisen_pressure(rho + d, E + dE, PAR) - gruneisen_pressure(rho - d, E - dE, PAR)) / (2 * d)
    # Central differences: truncation O(d²) ≈ 1e-12 relative; 1e-6 leaves room for round-off.
    assert gruneisen_sound_speed(rho, E, PAR) ** 2 == pytest.approx(c2_fd, rel=1e-6)


def test_sound_speed_at_rest_is_C():
    assert gruneisen_sound_speed(RHO0, 0.0, PAR) == pytest.approx(C, rel=1e-14)


def test_pressure_cutoff_bounds_tension():
    par = eos_parameters(RHO0, C, S1, 0.0, 0.0, G0, A, pressure_cutoff=-0.001)
    assert gruneisen_pressure(2.0, 0.0, par) == -0.001
    assert gruneisen_pressure(2.6, 0.0, par) == gruneisen_pressure(2.6, 0.0, PAR)

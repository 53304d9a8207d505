"""The physics of one SPH pair (design §2.2, §4, §4.9), as `@njit(inline="always")` helpers
that the pair kernels of both geometries call (`rates.py` in 3D, `axisymmetric.py` in r–z):
the relative velocity, Monaghan's artificial viscosity, the limited Riemann solver's
dissipation, Morris' physical viscosity, δ-SPH's density diffusion and the Riemann
solver's pressure diffusion. Inlined, they compile to the arithmetic a kernel wrote out
by hand, in the same order, so the kernels' row loops stay vectorised.

`PairScheme` carries every numerical choice a pair kernel reads, as one argument.
"""
from __future__ import annotations

from typing import NamedTuple

from numba import njit


class PairScheme(NamedTuple):
    """The numerical choices of the pair kernels (built by `sph/settings.py: Settings.pair_scheme`)."""
    kernel_id: int = 0          # sph/kernels.py: KERNEL_IDS
    n_chunks: int = 2           # pair blocks (sph/rates.py: default_chunks)
    eta2: float = 0.01          # η² of the viscosities' 1/(r² + η²h̄²)
    viscosity: float = 0.0      # the physical viscosity μ (material.viscosity; 0: none)
    wall_pulls: bool = False    # impact.wall = "bilateral": wall pairs keep their tension
    riemann: bool = False       # sph.dissipation = "riemann": the limited Riemann solver's Π and diffusion
    riemann_eta: float = 3.0    # its limiter's η
    delta: float = 0.0          # δ-SPH's δ (0: no δ diffusion)
    volume_form: bool = False   # 3D momentum: (p_I + p_J)/(ρ_Iρ_J), the diffusing forms' partner
    squared: bool = True        # 3D momentum: p/ρ² (False: the printed eq. (7)'s p/ρ)
    want_curl: bool = False     # 3D continuity: |∇×v| for Balsara's limiter


@njit(cache=True, inline="always")
def relative_velocity(v, i, j, dx, dy, dz):
    """v_IJ = v_I − v_J and v_IJ·x_IJ (dy = 0 and the y column unused in the r–z plane)."""
    dvx = v[i, 0] - v[j, 0]
    dvy = v[i, 1] - v[j, 1]
    dvz = v[i, 2] - v[j, 2]
    return dvx, dvy, dvz, dvx * dx + dvy * dy + dvz * dz


@njit(cache=True, inline="always")
def viscous_denominator(r2, eta2, hbar):
    """1/(r² + η²h̄²), shared by Monaghan's μ_IJ and Morris' viscosity."""
    return 1.0 / (r2 + eta2 * hbar * hbar)


@njit(cache=True, inline="always")
def artificial_viscosity(vdotx, hbar, inv_denominator, cbar, rhobar, alpha, beta):
    """Monaghan's Π_IJ (design §4): (−α c̄ μ + β μ²)/ρ̄ for approaching pairs, else 0, with
    μ = h̄ v_IJ·x_IJ/(r² + η²h̄²); `inv_denominator` is 1/(r² + η²h̄²), shared with the
    physical viscosity. Returns (Π, μ); μ also enters the CFL time step.
    """
    # Written without a branch (μ = 0 for separating pairs): the sign of v·x varies from
    # pair to pair, and a mispredicted branch costs more than the arithmetic.
    mu = hbar * min(vdotx, 0.0) * inv_denominator
    return (-alpha * cbar * mu + beta * mu * mu) / rhobar, mu


@njit(cache=True, inline="always")
def pair_artificial_viscosity(vdotx, hbar, inv_denominator, c, rho, alpha, beta, i, j):
    """Π_IJ and μ_IJ of artificial_viscosity with the pair's means c̄, ρ̄, ᾱ, β̄ (each pair term is
    then symmetric under I ↔ J, as the half neighbour list needs)."""
    return artificial_viscosity(vdotx, hbar, inv_denominator, 0.5 * (c[i] + c[j]), 0.5 * (rho[i] + rho[j]),
                                0.5 * (alpha[i] + alpha[j]), 0.5 * (beta[i] + beta[j]))


@njit(cache=True, inline="always")
def riemann_dissipation(vdotx, r, hbar, inv_denominator, rho_i, rho_j, c_i, c_j, eta):
    """The dissipative part of the limited acoustic Riemann solver's interface pressure
    (Zhang, Hu & Adams 2017; design §4.9), as a Π_IJ of the momentum equation:
    2p* = 2p̄ + Z_h β (u_L − u_R), so Π = Z_h β (u_L − u_R)/(ρ_Iρ_J), with u_L − u_R = −v_IJ·x_IJ/r
    (positive where the pair closes), Z_h = 2Z_IZ_J/(Z_I + Z_J), c̄ = (Z_I + Z_J)/(ρ_I + ρ_J) and
    the limiter β = min(η·max(u_L − u_R, 0)/c̄, 1): zero for a separating pair, and growing with
    how fast a pair closes. Returns (Π, μ) as artificial_viscosity does (μ for the time step),
    and β for the continuity equation's pressure diffusion."""
    # Branch-free, so the pair loops stay vectorised: 1e-300 keeps a coincident pair (r = 0, a
    # particle on the wall and its image: v_IJ·x_IJ = 0) and Z_I + Z_J = 0 (both at c = 0) finite, Π = 0.
    mu = hbar * min(vdotx, 0.0) * inv_denominator
    du = -vdotx / (r + 1e-300)
    z_i = rho_i * c_i
    z_j = rho_j * c_j
    inv_z_sum = 1.0 / (z_i + z_j + 1e-300)
    beta = min(eta * max(du, 0.0) * (rho_i + rho_j) * inv_z_sum, 1.0)
    z_h = 2.0 * z_i * z_j * inv_z_sum
    pi_ = z_h * beta * du / (rho_i * rho_j)
    return (pi_ if r > 0.0 else 0.0), mu, (beta if r > 0.0 else 0.0)


@njit(cache=True, inline="always")
def pair_riemann_dissipation(vdotx, r, r2, hbar, eta2, rho, c, i, j, eta):
    """riemann_dissipation of the pair I, J."""
    return riemann_dissipation(vdotx, r, hbar, viscous_denominator(r2, eta2, hbar), rho[i], rho[j], c[i], c[j], eta)


@njit(cache=True, inline="always")
def riemann_pressure_diffusion(p, rho, c, i, j, limiter):
    """The Riemann solver's density diffusion per unit ∂W/∂r: (p_I − p_J)/Z̄ β², Z̄ = (Z_I + Z_J)/2
    (design §4.9; 1e-300 keeps Z̄ = 0, both cavitated, finite)."""
    z_mean = 0.5 * (rho[i] * c[i] + rho[j] * c[j])
    return (p[i] - p[j]) / (z_mean + 1e-300) * limiter * limiter


@njit(cache=True, inline="always")
def delta_coefficient(delta, hbar, c, i, j):
    """δ h̄ c̄ of δ-SPH's diffusion (Antuono et al. 2010)."""
    return delta * hbar * 0.5 * (c[i] + c[j])


@njit(cache=True, inline="always")
def delta_psi_gradient(rho, i, j, g, grad_sum_dot_x):
    """ψ_IJ·∇_I W_IJ of δ-SPH, ψ_IJ = 2(ρ_J − ρ_I) x_JI/r² − (⟨∇ρ⟩_I + ⟨∇ρ⟩_J), with g = (dW/dr)/r and
    `grad_sum_dot_x` = (⟨∇ρ⟩_I + ⟨∇ρ⟩_J)·x_IJ: zero in a linear density field."""
    return -2.0 * (rho[j] - rho[i]) * g - g * grad_sum_dot_x


@njit(cache=True, inline="always")
def morris_coefficient(viscosity, rho, i, j, x_dot_grad, inv_denominator):
    """K_IJ = 2μ/(ρ_Iρ_J) (x_IJ·∇_I W)/(r² + η²h̄²) of Morris' viscous force per unit partner mass,
    K_IJ v_IJ (design §2.2; K ≤ 0, its work −½K|v_IJ|² is heat)."""
    return 2.0 * viscosity / (rho[i] * rho[j]) * x_dot_grad * inv_denominator


@njit(cache=True, inline="always")
def ring_morris_coefficient(rbar, viscosity, x_dot_grad, inv_denominator):
    """Morris' coefficient in r–z, per 2π A_I A_J (sph/axisymmetric.py's module docstring): the
    pair's mean ring radius r̄ times 2μ (x_IJ·∇W)/(r² + η²h̄²); the densities cancel."""
    return rbar * 2.0 * viscosity * x_dot_grad * inv_denominator


@njit(cache=True, inline="always")
def wall_pair_pressure(p_k, keep):
    """A pressure in a pair with the wall: p where the wall pulls (keep = 1), else max(p, 0),
    the wall only pushing (keep = 0; a select, not a branch, for the vectoriser)."""
    return keep * p_k + (1.0 - keep) * max(p_k, 0.0)

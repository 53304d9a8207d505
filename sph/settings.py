"""What the SPH loop reads from the case, resolved once (design §4): the model and the
numerical choices, shared by the 3D and the r–z step."""
from __future__ import annotations

import dataclasses

from impact.case import Case

from .kernels import KERNEL_IDS, PRINTED_QUADRATIC
from .pair_terms import PairScheme

# The sph.formulation values that take some of the paper's eqs. (7), (11) and (13) as printed
# (design §4.10), and which of the three each takes as printed.
PRINTED_EQUATIONS = {"paper_as_printed": (7, 11, 13), "paper_printed_h_dimension": (7, 11),
                     "paper_printed_normalised_kernel": (7, 13)}
PRINTED_FORMULATIONS = tuple(PRINTED_EQUATIONS)


@dataclasses.dataclass
class Settings:
    """What the loop reads from the case, resolved once: the model and the numerical choices."""
    kernel_id: int
    alpha_max: float
    alpha_min: float
    beta_max: float
    eta2: float
    av_decay: float
    switch: bool            # Morris–Monaghan evolves α per particle
    limiter: bool           # Balsara multiplies α and β by the shear limiter f
    wall_pulls: bool        # impact.wall = "bilateral"
    viscosity: float
    variable_h: bool
    use_summation: bool
    eos: object
    courant: float
    history_every: int
    body_every: int
    h0: float
    skin: float
    max_energy_error: float
    radial_fixed: bool = False   # sph.uniaxial_strain (r–z)
    riemann: bool = False        # sph.dissipation = "riemann": the limited acoustic Riemann solver
    riemann_eta: float = 3.0
    delta: float = 0.0           # δ-SPH's δ (0: no density diffusion)
    # sph.formulation = "paper_as_printed" (design §4.10): eq. (7)'s σ/ρ for σ/ρ², eq. (13)'s
    # dh/dt = h∇·v for (h/3)∇·v (the kernel is PRINTED_QUADRATIC); the two other printed
    # formulations correct one of them (PRINTED_EQUATIONS)
    density_power: float = 2.0
    h_rate_dimension: float = 3.0

    @property
    def diffuses(self) -> bool:
        """Whether the dissipation form diffuses density (the Riemann solver, δ-SPH)."""
        return self.riemann or self.delta > 0.0

    def pair_scheme(self, n_chunks: int) -> PairScheme:
        """The choices the pair kernels read, as one argument (sph/pair_terms.py)."""
        return PairScheme(kernel_id=int(self.kernel_id), n_chunks=int(n_chunks), eta2=float(self.eta2),
                          viscosity=float(self.viscosity), wall_pulls=bool(self.wall_pulls),
                          riemann=bool(self.riemann), riemann_eta=float(self.riemann_eta), delta=float(self.delta),
                          volume_form=bool(self.diffuses), squared=self.density_power == 2.0,
                          want_curl=bool(self.limiter))

    @classmethod
    def of(cls, case: Case, h0: float) -> "Settings":
        form = case["sph.dissipation"]
        av = form == "artificial_viscosity"
        # The Riemann solver needs no artificial viscosity; δ-SPH takes a small constant one (β = 0).
        alpha_max = case["sph.av_alpha"] if av else (case["sph.delta_alpha"] if form == "delta_sph" else 0.0)
        printed = PRINTED_EQUATIONS.get(case["sph.formulation"], ())
        return cls(kernel_id=PRINTED_QUADRATIC if 11 in printed else KERNEL_IDS[case["sph.kernel"]],
                   alpha_max=alpha_max, density_power=1.0 if 7 in printed else 2.0,
                   h_rate_dimension=1.0 if 13 in printed else 3.0,
                   alpha_min=min(case["sph.av_alpha_min"], alpha_max), beta_max=case["sph.av_beta"] if av else 0.0,
                   eta2=case["sph.av_eta2"], av_decay=case["sph.av_decay"],
                   switch=av and case["sph.av_switch"] in ("morris_monaghan", "morris_monaghan_balsara"),
                   limiter=av and case["sph.av_switch"] in ("balsara", "morris_monaghan_balsara"),
                   riemann=form == "riemann", riemann_eta=case["sph.riemann_eta"],
                   delta=case["sph.delta"] if form == "delta_sph" else 0.0,
                   wall_pulls=case["impact.wall"] == "bilateral", viscosity=case["material.viscosity"],
                   variable_h=case["sph.variable_h"], use_summation=case["sph.density"] == "summation",
                   eos=case.eos(), courant=case["sph.courant"], history_every=case["sph.history_every"],
                   body_every=case["sph.body_every"], h0=h0, skin=case["sph.neighbour_skin"] * h0,
                   max_energy_error=case["sph.max_energy_error"], radial_fixed=case["sph.uniaxial_strain"])

"""The SPH's case keys, section [sph] (design §4), and its planning figures for the memory
check: merged into the one table of impact/case.py by impact/solvers.py."""
from __future__ import annotations

import math

from impact.parameters import MIN_COURANT, REQUIRED, Parameter as P, driver_parameters, nonnegative, positive

PARAMETERS = {
    "sph.geometry": P("choice", "3d", "the paper's 3D particles, or the same method in r–z, each particle a ring "
                      "(design §4.8)", choices=("3d", "axisymmetric")),
    "sph.uniaxial_strain": P("bool", False, "r–z only: hold v_r = 0 everywhere, a column inside a frictionless "
                             "outer wall (the water-hammer verification, as fem.uniaxial_strain)"),
    "sph.layout": P("choice", "rings", "initial particles: the paper's 16×92 model, rings or a lattice",
                    choices=("paper", "rings", "lattice")),
    "sph.resolution": P("int", 1, "particle spacing divided by this factor", positive, "an integer >= 1"),
    "sph.spacing": P("length", 0.0, "base particle spacing for rings/lattice (0: R/5.5)",
                     nonnegative, "a length >= 0"),
    "sph.t_end": P("time", REQUIRED, "end time of the SPH run", positive, "a time > 0"),
    "sph.snapshots": P("times", (), "times of the particle snapshots"),
    "sph.kernel": P("choice", "quadratic", "smoothing kernel",
                    choices=("quadratic", "cubic_spline", "wendland_c2")),
    "sph.h_factor": P("dimensionless", 1.3, "initial h over particle spacing",
                      lambda x: 0.8 <= x <= 3.0, "a number in [0.8, 3]"),
    "sph.variable_h": P("bool", True, "evolve h by dh/dt = (h/3)∇·v (design §2.3)"),
    "sph.formulation": P("choice", "corrected",
                         "the equations: corrected (design §2), or paper_as_printed, the paper's eqs. (7), (11) and (13) "
                         "as printed (no squares in the momentum equation, the quadratic kernel's 1/(πh³), dh/dt = h∇·v; "
                         "design §4.10), in 3D with the quadratic kernel and the artificial viscosity only; "
                         "paper_printed_h_dimension, the same with eq. (13) given its dimension, dh/dt = (h/3)∇·v; "
                         "paper_printed_normalised_kernel, the same with eq. (11) normalised (design §4.10: which "
                         "printed equation stops the printed scheme at 24 µs)",
                         choices=("corrected", "paper_as_printed", "paper_printed_h_dimension",
                                  "paper_printed_normalised_kernel")),
    "sph.density": P("choice", "continuity", "density by the continuity equation or by summation",
                     choices=("continuity", "summation")),
    "sph.courant": P("dimensionless", 0.3, "Courant number of the CFL time step",
                     lambda x: MIN_COURANT <= x <= 1, f"a number in [{MIN_COURANT:g}, 1]"),
    "sph.dissipation": P("choice", "artificial_viscosity",
                         "the dissipation (design §4.9): Monaghan's artificial viscosity with sph.av_switch and the "
                         "sph.av_* keys, the acoustic Riemann solver with a low-dissipation limiter in the momentum "
                         "and continuity equations (sph.riemann_eta), or δ-SPH density diffusion (sph.delta) with "
                         "a small constant artificial viscosity (sph.delta_alpha)",
                         choices=("artificial_viscosity", "riemann", "delta_sph")),
    "sph.riemann_eta": P("dimensionless", 3.0, "Riemann limiter η: β = min(η·max(u_L − u_R, 0)/c̄, 1) (Zhang, Hu & "
                         "Adams 2017)", positive, "a number > 0"),
    "sph.delta": P("dimensionless", 0.1, "δ-SPH density-diffusion coefficient δ (Antuono et al. 2010)",
                   nonnegative, "a number >= 0"),
    "sph.delta_alpha": P("dimensionless", 0.02, "δ-SPH's own constant artificial viscosity α (β = 0)",
                         nonnegative, "a number >= 0"),
    "sph.av_alpha": P("dimensionless", 1.0, "Monaghan artificial viscosity α (the maximum, with the switch)",
                      nonnegative, "a number >= 0"),
    "sph.av_beta": P("dimensionless", 2.0, "Monaghan artificial viscosity β (scaled with α/av_alpha)",
                     nonnegative, "a number >= 0"),
    "sph.av_switch": P("choice", "morris_monaghan_balsara",
                       "artificial viscosity: Morris–Monaghan α between av_alpha_min and av_alpha with Balsara's "
                       "shear limiter (the default, chosen by the README's dissipation study), the limiter on a "
                       "constant α (balsara), constant α (none), or Morris–Monaghan alone",
                       choices=("balsara", "none", "morris_monaghan", "morris_monaghan_balsara")),
    "sph.av_alpha_min": P("dimensionless", 0.05, "floor of the Morris–Monaghan α", nonnegative, "a number >= 0"),
    "sph.av_decay": P("dimensionless", 0.2, "Morris–Monaghan decay: α relaxes over h/(av_decay·c)",
                      positive, "a number > 0"),
    "sph.av_eta2": P("dimensionless", 0.01, "η²/h² regulariser of the viscosity terms", positive, "a number > 0"),
    "sph.neighbour_skin": P("dimensionless", 0.1, "Verlet skin of the neighbour list, in units of h0 (0: rebuild every step)",
                            nonnegative, "a number >= 0"),
    "sph.body_every": P("int", 20, "recompute the body connected to the axis (shape.*_body) every this many "
                        "steps; rows between repeat the last value", positive, "an integer >= 1"),
    **driver_parameters("sph"),
}

# Planning figures for the memory check, with a margin over what `make bench` measures
# (about 0.9 kB per particle beyond the interpreter's own).
BYTES_PER_UNIT = 1500
PAPER_PARTICLES = 1472   # sph/layout.py PAPER_MODEL: 16 layers x 92 (tests/test_layout.py ties the two)
PAPER_RZ_PARTICLES = 96  # its r–z form: 16 layers x 6 rings
# What check_memory says: the key that sizes a run, what it counts, and how the count grows.
MEMORY = {"key": "sph.resolution", "what": "particles", "bytes_per_unit": BYTES_PER_UNIT, "power": 3,
          "size_key": "sph.spacing"}


def base_spacing(case) -> float:
    """The rings/lattice particle spacing before the resolution factor: sph.spacing, or
    R/5.5 when it is 0."""
    return case["sph.spacing"] or case.radius / 5.5


def estimated_size(case) -> int:
    """Particles the case will make, estimated before allocating."""
    R, H = case.radius, case.height
    k = case["sph.resolution"]
    if case["sph.geometry"] == "axisymmetric":
        return int(PAPER_RZ_PARTICLES * k * k * 1.2) if case["sph.layout"] == "paper" else \
            int(R * H / (base_spacing(case) / k) ** 2) + 1
    if case["sph.layout"] == "paper":
        return PAPER_PARTICLES * k ** 3
    spacing = base_spacing(case) / k
    return int(math.pi * R * R * H / spacing ** 3) + 1


# Planning figures for the order of a study's runs (studies/execute.py: the longest first):
# particle-steps per CPU second on one core, at h = 1.3 spacings, as the paper and r–z
# studies' records measure them on a 2-core x86_64 host (3D lattice 3.4e5–4.7e5, r–z
# 7e5–8e5), and the seconds a run takes to start. Only the order depends on them.
PARTICLE_STEPS_PER_S = {"3d": 4e5, "axisymmetric": 8e5}
START_S = 2.0
PAPER_SPACING = 0.045    # cm: the paper layout's ring spacing at resolution 1 (design §4)


def signal_alpha(case) -> float:
    """The α that sets the CFL step (sph/integrate.py: cfl_time_step) over most of a run:
    the constant α of `none` and `balsara` (f = 1 in compression), the floor of the
    Morris–Monaghan forms, δ-SPH's own α, none for the Riemann solver."""
    form = case["sph.dissipation"]
    if form == "riemann":
        return 0.0
    if form == "delta_sph":
        return case["sph.delta_alpha"]
    return case["sph.av_alpha"] if case["sph.av_switch"] in ("none", "balsara") else case["sph.av_alpha_min"]


def estimated_cpu_s(case) -> float:
    """CPU seconds the run will take on one core, estimated before it starts: particles ×
    steps × partners, the steps from the CFL step at the initial spacing s,
    Δt = courant·h/(C(1 + 1.2α)) with h = h_factor·s."""
    k = case["sph.resolution"]
    spacing = (PAPER_SPACING if case["sph.layout"] == "paper" else base_spacing(case)) / k
    h_factor = case["sph.h_factor"]
    dt = case["sph.courant"] * h_factor * spacing / (case["material.eos.C"] * (1.0 + 1.2 * signal_alpha(case)))
    dims = 2 if case["sph.geometry"] == "axisymmetric" else 3
    work = estimated_size(case) * (case["sph.t_end"] / dt) * (h_factor / 1.3) ** dims
    return START_S + work / PARTICLE_STEPS_PER_S[case["sph.geometry"]]

"""The FEM reference's case keys, section [fem] (design §5), and its planning figures for
the memory check: merged into the one table of impact/case.py by impact/solvers.py."""
from __future__ import annotations

import math

from impact.parameters import MIN_COURANT, REQUIRED, Parameter as P, driver_parameters, nonnegative, positive

PARAMETERS = {
    "fem.element_size": P("length", 0.01, "element size of the r–z mesh", positive, "a length > 0"),
    "fem.refine": P("int", 1, "element size divided by this factor", positive, "an integer >= 1"),
    "fem.t_end": P("time", REQUIRED, "end time of the FEM run (or first inverted element)", positive, "a time > 0"),
    "fem.snapshots": P("times", (), "times of the mesh snapshots"),
    "fem.courant": P("dimensionless", 0.9, "safety factor of the stable time step",
                     lambda x: MIN_COURANT <= x <= 1, f"a number in [{MIN_COURANT:g}, 1]"),
    "fem.bulk_q1": P("dimensionless", 1.5, "quadratic bulk viscosity coefficient Q1", nonnegative, "a number >= 0"),
    "fem.bulk_q2": P("dimensionless", 0.06, "linear bulk viscosity coefficient Q2", nonnegative, "a number >= 0"),
    "fem.hourglass_qh": P("dimensionless", 0.1, "Flanagan–Belytschko viscous hourglass coefficient",
                          nonnegative, "a number >= 0"),
    "fem.uniaxial_strain": P("bool", False, "hold v_r = 0 everywhere (a verification mode: 1D strain)"),
    "fem.mode": P("choice", "lagrangian",
                  "lagrangian (stops at the first invalid element) or ale (rezone and remap, design §5)",
                  choices=("lagrangian", "ale")),
    "fem.validity": P("choice", "corners",
                      "when an element is invalid: a non-positive corner Jacobian, or a non-positive "
                      "one-point (centroid) volume as in LS-DYNA's default solid",
                      choices=("corners", "centroid")),
    "fem.ale_min_quality": P("dimensionless", 0.9,
                             "ALE: rezone when the smallest scaled corner Jacobian falls below this",
                             lambda x: 0 < x < 1, "a number in (0, 1)"),
    "fem.ale_dt_ratio": P("dimensionless", 0.9,
                          "ALE: also rezone when the stable time step falls below this fraction of its value "
                          "after the last rezone (thinning elements keep their corner angles)",
                          lambda x: 0 < x < 1, "a number in (0, 1)"),
    "fem.ale_check_every": P("int", 20, "ALE: check the mesh quality every this many steps", positive,
                             "an integer >= 1"),
    "fem.ale_surface": P("dimensionless", 0.5,
                         "ALE: how far free-surface nodes move towards equal arc-length spacing along the "
                         "surface at a rezone (0: they stay)", lambda x: 0 <= x <= 1, "a number in [0, 1]"),
    "fem.ale_surface_height": P("dimensionless", 0.5,
                                "ALE: blend of the outer free surface's node spacing from equal arc length (0) "
                                "towards equal height (1): fewer layers along a sheet on the wall, so thicker "
                                "elements in its neck", lambda x: 0 <= x < 1, "a number in [0, 1)"),
    "fem.ale_remesh": P("bool", False,
                        "ALE: move to a new grid (other element counts, same body) when the rezone cannot "
                        "keep the old one valid or the time step has collapsed (reference_fem/remesh.py)"),
    "fem.ale_remesh_dt_ratio": P("dimensionless", 0.1,
                                 "ALE: remesh when the stable time step falls below this fraction of its value "
                                 "after the last remesh", lambda x: 0 < x < 1, "a number in (0, 1)"),
    "fem.ale_erosion_dt_ratio": P("dimensionless", 0.02,
                                  "ALE: erode an element (no more stress, its internal energy recorded as "
                                  "energy.eroded, its mass kept on its nodes) when its stable time step falls "
                                  "below this fraction of the first step's, or when it folds between rezones; "
                                  "0: never (the run stops at the first folded element). Relative to the "
                                  "first step, so the eroded thickness scales with the element size",
                                  lambda x: 0 <= x < 1, "a number in [0, 1)"),
    "fem.ale_max_eroded_mass": P("dimensionless", 0.75,
                                 "ALE: stop as failed when the eroded mass exceeds this fraction of the total",
                                 lambda x: 0 < x <= 1, "a number in (0, 1]"),
    "fem.ale_sweeps": P("int", 10, "ALE: Winslow smoothing sweeps per rezone", positive, "an integer >= 1"),
    **driver_parameters("fem"),
}

# Planning figure for the memory check, with a margin over what `make bench` measures (about
# 0.6 kB per element beyond the interpreter's own).
BYTES_PER_UNIT = 1000
MEMORY = {"key": "fem.refine", "what": "elements", "bytes_per_unit": BYTES_PER_UNIT, "power": 2,
          "size_key": "fem.element_size"}


def estimated_size(case) -> int:
    """Elements the case will make, estimated before allocating."""
    size = case["fem.element_size"] / case["fem.refine"]
    return math.ceil(case.radius / size) * math.ceil(case.height / size)


# Planning figures for the order of a study's runs (studies/execute.py: the longest first),
# from the records on a 2-core x86_64 host, one core: element-steps per CPU second, and steps
# per µs as a multiple of C/element size (Lagrangian 8, from 436 steps/µs at 0.01 cm to 10.95 µs;
# ALE 40, its rezoned mesh keeping the smallest elements: 27–49 on 0.02–0.005 cm to 90 µs).
ELEMENT_STEPS_PER_S = {"lagrangian": 2.8e6, "ale": 1.15e6}
STEPS_PER_TRANSIT = {"lagrangian": 8.0, "ale": 40.0}
START_S = 2.0


def estimated_cpu_s(case) -> float:
    """CPU seconds the run will take on one core, estimated before it starts."""
    mode = case["fem.mode"]
    size = case["fem.element_size"] / case["fem.refine"]
    steps = STEPS_PER_TRANSIT[mode] * case["fem.t_end"] * case["material.eos.C"] / size
    return START_S + estimated_size(case) * steps / ELEMENT_STEPS_PER_S[mode]

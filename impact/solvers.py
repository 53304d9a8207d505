"""The registry of solvers: which package solves a case section, and where it declares its
keys. Everything that dispatches on a solver (the case table, the studies, the command line)
reads this one table instead of spelling the solver names.

A solver package `P` has `P/parameters.py` with `PARAMETERS` (its section's keys, design §1),
`estimated_size(case)` and `MEMORY` (impact/host.py: check_memory), `estimated_cpu_s(case)`
(a study's order), and `P/__main__.py` with
its `COMMAND` (impact/cli.py: RunCommand). Every section declares the keys the shared layer
reads by the section's name: `t_end`, `snapshots` (impact/case.py, impact/schedule.py) and
`min_dt_ratio`, `max_steps` (impact/interrupt.py: check_time_step).
"""
from __future__ import annotations

import dataclasses
import functools
import importlib


@dataclasses.dataclass(frozen=True)
class Solver:
    section: str              # the case section of its settings, and the record's `method`
    package: str              # the Python package that solves it
    label: str                # how reports name it
    libraries: tuple          # the numerical libraries its results depend on (studies' fingerprint)

    @property
    def parameters(self):
        return importlib.import_module(f"{self.package}.parameters")


SOLVERS = {
    "sph": Solver("sph", "sph", "SPH", ("numpy", "numba", "scipy")),
    "fem": Solver("fem", "reference_fem", "FEM", ("numpy", "numba", "scipy", "scikit-fem")),
}


@functools.lru_cache(maxsize=1)
def solver_parameters() -> dict:
    """Every solver's keys, in registry order (each table's keys start with its section)."""
    table = {}
    for solver in SOLVERS.values():
        own = solver.parameters.PARAMETERS
        stray = [k for k in own if not k.startswith(solver.section + ".")]
        if stray:
            raise RuntimeError(f"{solver.package}/parameters.py declares keys outside [{solver.section}]: {stray}")
        table.update(own)
    return table

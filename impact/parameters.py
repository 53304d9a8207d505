"""Declaring a case key (design §1 "Case files"): `Parameter`, what each of the tables is made
of: the physical model's (impact/case.py MODEL_PARAMETERS) and each solver's own section
(sph/parameters.py, reference_fem/parameters.py), merged into the one table
`impact.case.parameters()` that a case is validated against.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable

REQUIRED = object()


class CaseError(ValueError):
    """A case that cannot be run; the message says which key, which value, what is allowed."""


@dataclasses.dataclass(frozen=True)
class Parameter:
    kind: str                 # unit kind (impact.units), or "str", "int", "bool", "choice", "times"
    default: Any
    meaning: str
    check: Callable[[Any], bool] | None = None
    allowed: str = ""         # words for the error message when `check` fails
    choices: tuple = ()


def positive(x):
    return x > 0


def nonnegative(x):
    return x >= 0


# Below this a Courant number only makes a run crawl: 1e-3 is 300x below the SPH default.
MIN_COURANT = 1e-3
# The time-step collapse rule (impact.interrupt.check_time_step), the same for both solvers.
MIN_DT_RATIO = 1e-4
MIN_DT_MEANING = ("stop as failed when the time step falls below this fraction of the first step's (a "
                  "collapsed step: the run would never end)")
MAX_STEPS = 100_000_000
MAX_STEPS_MEANING = ("stop as failed when the time step is so small that reaching t_end would take more than "
                     "this many steps")
# No count a case may give is larger (a resolution, an interval): a bigger integer is refused
# before any size is computed from it.
MAX_INTEGER = 1_000_000_000



def driver_parameters(section: str) -> dict:
    """The keys every solver's section holds for the shared driver (impact/driver.py and
    impact/interrupt.py read them by the section's name): history stride, energy-drift limit
    and the two time-step-collapse rules."""
    return {
        f"{section}.history_every": Parameter("int", 1, "write a history row every this many steps", positive,
                                              "an integer >= 1"),
        f"{section}.max_energy_error": Parameter(
            "dimensionless", 0.05, "stop as failed when |total energy − initial| exceeds this fraction of the initial",
            positive, "a number > 0"),
        f"{section}.min_dt_ratio": Parameter("dimensionless", MIN_DT_RATIO, MIN_DT_MEANING, lambda x: 0 < x < 1,
                                             "a number in (0, 1)"),
        f"{section}.max_steps": Parameter("int", MAX_STEPS, MAX_STEPS_MEANING, positive, "an integer >= 1"),
    }

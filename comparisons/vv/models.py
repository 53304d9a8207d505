"""The physical model a record solves (design §6): records of different models are never
compared. The model is the resolved case's keys outside every solver's own section."""
from __future__ import annotations

import math

from impact.contract import RecordError
from impact.solvers import SOLVERS


def is_physical_key(key: str) -> bool:
    """A key of the physical model (geometry, impact, material, material.eos): not the name,
    not a solver's setting, not the ensemble member (impact/ensemble.py: the same model, its
    initial points moved by round-off's size)."""
    return key != "name" and not key.startswith(("ensemble.", *(f"{name}." for name in SOLVERS)))


def physical_model(summary) -> dict:
    """The physical model a record solves: its resolved case's physical keys, as stored in
    JSON (an infinite float as the string "-inf" or "inf"). For a case file itself, pass
    {"resolved_case": case.to_dict()}."""
    try:
        values = summary["resolved_case"]["values"]
    except (KeyError, TypeError):
        raise RecordError("the record has no resolved_case: its physical model is unknown, "
                          "so it cannot be compared with anything; run it again") from None
    return {k: v for k, v in values.items() if is_physical_key(k)}


def _as_number(value):
    """A JSON number (not a bool), or an infinity written as a string, as a float; else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if value in ("-inf", "inf"):
        return float(value)
    return None


def _same_value(a, b) -> bool:
    x, y = _as_number(a), _as_number(b)
    if x is not None and y is not None:
        # Internal-unit floats from the same case file agree to the last bits; 1e-12 allows
        # only the rounding of a unit conversion done in another order.
        return x == y or math.isclose(x, y, rel_tol=1e-12, abs_tol=0.0)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_value(u, v) for u, v in zip(a, b))
    return type(a) is type(b) and a == b


def model_difference(there: dict, here: dict) -> str | None:
    """The first physical key (sorted) where two models differ, as "key 'K' is A there and B
    here", or None when they are the same model. A key that one model lacks is a difference."""
    def show(model, key):
        return repr(model[key]) if key in model else "absent"
    for key in sorted(set(there) | set(here)):
        if key not in there or key not in here or not _same_value(there[key], here[key]):
            return f"key {key!r} is {show(there, key)} there and {show(here, key)} here"
    return None


def one_physical_model(case, case_label, runs) -> str | None:
    """Why these runs cannot be compared (design §6: records of different physical models are
    never compared), or None. The first run is compared with the case file, every other run
    with the first, so all of them with each other and with the case; the message names the
    two sides and the first key that differs."""
    anchor = (case_label, physical_model({"resolved_case": case.to_dict()}))
    for i, run in enumerate(runs):
        try:
            model = physical_model(run.summary)
        except RecordError as exc:
            return f"{run.path}: {exc}"
        diff = model_difference(model, anchor[1])
        if diff:
            return f"{run.path} solves a different physical model than {anchor[0]}: {diff}; comparisons need one model"
        if i == 0:
            anchor = (run.path, model)
    return None

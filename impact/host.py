"""The machine a run is on: the memory it may still use, and the check that a case fits in
it before anything is allocated (design §10)."""
from __future__ import annotations

import os
from pathlib import Path

from .parameters import CaseError
from .solvers import SOLVERS


def available_memory() -> int:
    """Bytes this process may still use: MemAvailable, capped by a cgroup limit if one is set."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return 1 << 62
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit.isdigit():
            avail = min(avail, int(limit))
    except OSError:
        pass
    return avail


def estimated_cpu_s(case, solver: str) -> float:
    """CPU seconds a run of `case` will take on one core, estimated before it starts (the
    solver's parameters.py says from what): a study starts the longest first."""
    return float(SOLVERS[solver].parameters.estimated_cpu_s(case))


def estimated_size(case, solver: str) -> int:
    """Particles or elements the case will make for `solver`, from its own estimate."""
    return SOLVERS[solver].parameters.estimated_size(case)


def check_memory(case, solver: str, available: int | None = None):
    """CaseError naming the key that sizes the run when it would not fit in memory: the
    solver's MEMORY says which key, what it counts, bytes per unit and how the count grows
    with the key (size ∝ factor^power)."""
    available = available_memory() if available is None else available
    memory = SOLVERS[solver].parameters.MEMORY
    size = estimated_size(case, solver)
    key, what = memory["key"], memory["what"]
    need = size * memory["bytes_per_unit"]
    if need <= available:
        return
    shrink = (available / need) ** (1.0 / memory["power"])
    size_key = memory.get("size_key")
    if size_key and case[key] == 1 and case[size_key]:
        # An element size rather than a factor: the size that would fit.
        key, value = size_key, case[size_key]
        allowed = f"{size_key} >= {value / shrink:.3g} cm here"
    else:
        value = case[key]
        allowed = f"{key} <= {max(int(value * shrink), 0)} here"
    raise CaseError(f"{case.source}: key {key!r} has value {value}: about {size:.3g} {what}, which need about "
                    f"{need / 1e9:.3g} GB, more than the {available / 1e9:.3g} GB available on this machine; "
                    f"allowed: {allowed}")

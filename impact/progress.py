"""Progress of a long run on a terminal (simulated time, step, Δt, ETA); silent in CI
or when stderr is not a terminal. Shared by both solvers."""
from __future__ import annotations

import os
import sys


def progress_bar(t_end: float, label: str):
    """A tqdm bar over simulated µs, or None where progress should not be shown."""
    if not sys.stderr.isatty() or os.environ.get("CI"):
        return None
    from tqdm import tqdm
    return tqdm(total=t_end, unit="us", desc=label, file=sys.stderr,
                bar_format="{desc} {n:.3f}/{total:.1f} us |{bar}| {elapsed}<{remaining} {postfix}")


def advance(bar, t: float, step: int, dt: float):
    if bar is not None:
        bar.set_postfix_str(f"step {step} dt {dt:.2e} us", refresh=False)
        bar.update(t - bar.n)

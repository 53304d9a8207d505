"""The Numba compilations a run pays for (design §8): the first is announced, so a cold first
run is not silent for the tens of seconds it compiles, and all are timed, so the time loop's
rate is reported without them and the compile time beside it.

Numba broadcasts "numba:compile" around a real compilation only, not around a load from its
cache (numba.core.event), so a warm run neither prints nor counts anything.
"""
from __future__ import annotations

import sys
import time


class CompileWatch:
    """Context manager: while active, the first compilation prints one line naming `what`, and
    every compilation's wall time is kept (nested ones, a kernel calling another, once)."""

    def __init__(self, what: str):
        self.what = what
        self.intervals: list[tuple[float, float]] = []
        self._depth = 0
        self._since = 0.0
        self._listener = None

    def __enter__(self):
        from numba.core import event

        watch = self

        class _Listener(event.Listener):
            def on_start(self, ev):
                watch._start()

            def on_end(self, ev):
                watch._end()

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc):
        from numba.core import event

        event.unregister("numba:compile", self._listener)
        return False

    def _start(self):
        if self._depth == 0:
            if not self.intervals:
                print(f"compiling the {self.what} kernels (first run only; `jetbench compile` does it ahead)",
                      file=sys.stderr, flush=True)
            self._since = time.perf_counter()
        self._depth += 1

    def _end(self):
        self._depth -= 1
        if self._depth == 0:
            self.intervals.append((self._since, time.perf_counter()))

    def seconds(self, start: float = float("-inf"), end: float = float("inf")) -> float:
        """The compiling wall seconds within [start, end] (time.perf_counter's clock)."""
        return sum(max(0.0, min(b, end) - max(a, start)) for a, b in self.intervals)

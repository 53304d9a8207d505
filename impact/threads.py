"""The Numba threads a run may use, and more of them granted while it runs (design §3,
"Scheduling").

A study's worker starts a solver with NUMBA_NUM_THREADS set to the host's cores (the most it
could ever use) and its share of them in a grant file named by JETBENCH_THREAD_GRANT. When
nothing is left waiting and cores fall idle, the worker writes a larger number there and sends
SIGUSR1; the run takes it up at the top of its next step. The results do not depend on it: the
SPH fixes its blocks of pairs from the launch maximum (sph/rates.py: default_chunks), and the
FEM's parallel loops write per element or per node. Without the variable nothing here acts.
"""
from __future__ import annotations

import os
import signal
from pathlib import Path

GRANT_ENV = "JETBENCH_THREAD_GRANT"
# Written beside the grant file once the handler is installed: before it, SIGUSR1 would end
# the process (its default action), so the worker signals only when it exists.
LISTENING_SUFFIX = ".listening"


def launch_maximum() -> int:
    """The threads the process was started with (NUMBA_NUM_THREADS, else the cores)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def read_grant(path) -> int | None:
    """The number in the grant file, clamped to [1, launch_maximum()]; None if unreadable."""
    try:
        n = int(Path(path).read_text().strip())
    except (OSError, ValueError):
        return None
    return max(1, min(n, launch_maximum()))


def granted_threads() -> int:
    """The threads this run may use now: the grant, or all it was started with."""
    path = os.environ.get(GRANT_ENV)
    n = read_grant(path) if path else None
    return launch_maximum() if n is None else n


class ThreadGrant:
    """Takes up a new grant at a step top, after SIGUSR1 said there is one. `usable(n)` maps
    a grant to the threads the solver wants of it (the FEM keeps one on a small mesh)."""

    def __init__(self, usable=lambda n: n):
        self.path = os.environ.get(GRANT_ENV)
        self.usable = usable
        self.pending = False
        self.taken: list[int] = []      # the thread counts taken up, in order
        if self.path:
            # Left installed until the process ends: a late signal must not kill a finished run.
            signal.signal(signal.SIGUSR1, self._signalled)
            self.pending = True
            self.apply()               # the initial grant, before the run builds its state
            Path(self.path + LISTENING_SUFFIX).touch()

    def _signalled(self, signum, frame):
        self.pending = True

    def apply(self) -> int | None:
        """At a step top: the threads now in use if a grant was taken up, else None."""
        if not self.pending:
            return None
        self.pending = False
        n = read_grant(self.path)
        if n is None:
            return None
        import numba

        threads = max(1, min(self.usable(n), launch_maximum()))
        numba.set_num_threads(threads)
        if not self.taken or self.taken[-1] != threads:
            self.taken.append(threads)
        return threads

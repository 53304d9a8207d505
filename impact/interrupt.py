"""SIGINT and SIGTERM as a stop request that a time loop polls once a step (SPEC §10).

A signal never lands in the middle of a step: the loop sees the request at the top of the
next one, where its state is whole, saves a checkpoint and ends with status "interrupted".
A second Ctrl-C stops at once (KeyboardInterrupt), without a checkpoint.
"""
from __future__ import annotations

import signal
import threading


class StopRequest:
    """Context manager: while active, SIGINT/SIGTERM set `signal_name` instead of killing."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self._previous = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""

    def _handle(self, signum, frame):
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signum = signum

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()
        return False


def serve_at_step_top(stop: StopRequest, writer, module: str, t: float, step: int, first_step: int,
                      checkpoint_every: int, elapsed_s: float, state):
    """What both time loops do at the top of a step, where their state is whole.

    Publishes a periodic checkpoint when one is due (`state()` gives the solver's state);
    when a stop was requested, returns (message, state) for the interrupted record, and the
    loop ends. Otherwise returns None.
    """
    if stop.requested:
        return (f"{stop.signal_name} at t = {t:.6g} us, step {step}; "
                f"continue with: python -m {module} run CASE --out DIR --resume", state())
    if checkpoint_every > 0 and step > first_step and step % checkpoint_every == 0:
        writer.checkpoint(f"checkpoint at t = {t:.6g} us, step {step}; the run was going on",
                          t, step, elapsed_s, state())
    return None

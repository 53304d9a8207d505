"""How a time loop ends early (SPEC §10), the same for both solvers.

SIGINT and SIGTERM are a stop request that the loop polls once a step: a signal never lands
in the middle of a step; the loop sees it at the top of the next one, where its state is
whole, saves a checkpoint and ends with status "interrupted". A second Ctrl-C stops at once
(KeyboardInterrupt), without a checkpoint. A numerical blow-up (`BlowUp`) ends it "failed".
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


class BlowUp(RuntimeError):
    """A numerically unsound state: the run ends "failed" with this message as its diagnosis."""


def check_energy_drift(total: float, initial: float, limit: float, key: str, t: float, culprit):
    """BlowUp when |total − initial| > limit·initial (SPEC §10); `culprit()` names, only then,
    the particle or element to look at."""
    drift = (total - initial) / initial
    if not abs(drift) <= limit:
        raise BlowUp(f"total energy changed by {100 * drift:+.3g} % of its initial value (limit {key} = "
                     f"{100 * limit:.3g} %) at t = {t:.6g} us; {culprit()}")


class TimeLoop:
    """How a solver's time loop ends, for both solvers: a context manager around the loop.

    Inside it SIGINT/SIGTERM are stop requests, served by `at_step_top`; a BlowUp ends the run
    "failed" and a second Ctrl-C "interrupted" (no checkpoint), both with their message; any
    other exception drops the run's work directory and propagates. Afterwards `status`,
    `message` and `checkpoint` (the state of an interrupted run, or None) say how it ended.
    """

    def __init__(self, writer, module: str, checkpoint_every: int, t: float, step: int, bar=None):
        self.writer, self.module, self.checkpoint_every, self.bar = writer, module, checkpoint_every, bar
        self.first_step = step
        self.t, self.step = t, step
        self.stop = StopRequest()
        self.status, self.message, self.checkpoint = "complete", "", None

    @property
    def signal_name(self) -> str:
        return self.stop.signal_name

    def __enter__(self):
        self.stop.__enter__()
        return self

    def __exit__(self, exc_type, exc, tb):
        self.stop.__exit__()
        if self.bar is not None:
            self.bar.close()
        if exc_type is None:
            return False
        if issubclass(exc_type, BlowUp):
            self.status, self.message = "failed", str(exc)
            return True
        if issubclass(exc_type, KeyboardInterrupt):
            self.status = "interrupted"
            self.message = f"aborted by a second Ctrl-C at t = {self.t:.6g} us, step {self.step}; no checkpoint"
            return True
        self.writer.abandon()
        return False

    def at_step_top(self, t: float, step: int, elapsed_s: float, state) -> bool:
        """Call at the top of a step, where the solver's state is whole (`state()` gives it).

        Publishes a periodic checkpoint when one is due; when a stop was requested, ends the
        run "interrupted" with the state as its checkpoint and returns True (leave the loop).
        """
        self.t, self.step = t, step
        if self.stop.requested:
            self.status = "interrupted"
            self.message = (f"{self.stop.signal_name} at t = {t:.6g} us, step {step}; "
                            f"continue with: python -m {self.module} run CASE --out DIR --resume")
            self.checkpoint = state()
            return True
        every = self.checkpoint_every
        if every > 0 and step > self.first_step and step % every == 0:
            self.writer.checkpoint(f"checkpoint at t = {t:.6g} us, step {step}; the run was going on",
                                   t, step, elapsed_s, state())
        return False

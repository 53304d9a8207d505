"""How a time loop ends early (design §10), the same for both solvers.

SIGINT and SIGTERM are a stop request that the loop polls once a step: a signal never lands
in the middle of a step; the loop sees it at the top of the next one, where its state is
whole, saves a checkpoint and ends with status "interrupted". A second Ctrl-C is the same
request: the handler never raises, so no signal lands inside a compiled (Numba) call or
between a checkpoint's files, and no whole checkpoint is ever traded for none (Ctrl-\\,
SIGQUIT, ends at once and leaves the record as it was last published). A numerical blow-up
(`BlowUp`) ends it "failed".
"""
from __future__ import annotations

import math
import os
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

    # What a repeated Ctrl-C prints (os.write: a handler must not re-enter Python's buffered I/O).
    REPEATED = (b"\nnote: stopping at the top of the step now running, where the state is whole, with a "
                b"checkpoint; Ctrl-\\ ends at once and keeps the record as it was last published\n")

    def _handle(self, signum, frame):
        # Never raise here: a handler runs between bytecodes, possibly inside Numba's dispatch or
        # a checkpoint's write, where an exception turns into a SystemError or a half-written file.
        if self.signum is not None and signum == signal.SIGINT:
            os.write(2, self.REPEATED)
        if self.signum is None:
            self.signum = signum

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        self.restore()
        return False

    def hold(self):
        """From now on a signal is ignored (the record is being published, which a signal must
        not cut short); `restore` ends that."""
        for s in self._previous:
            signal.signal(s, signal.SIG_IGN)

    def restore(self):
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()


class BlowUp(RuntimeError):
    """A numerically unsound state: the run ends "failed" with this message as its diagnosis."""


def check_energy_drift(total: float, initial: float, limit: float, key: str, t: float, culprit):
    """BlowUp when |total − initial| > limit·initial (design §10); `culprit()` names, only then,
    the particle or element to look at."""
    drift = (total - initial) / initial
    if not abs(drift) <= limit:
        raise BlowUp(f"total energy changed by {100 * drift:+.3g} % of its initial value (limit {key} = "
                     f"{100 * limit:.3g} %) at t = {t:.6g} us; {culprit()}")


class TimeLoop:
    """How a solver's time loop ends, for both solvers: a context manager around the loop.

    Inside it SIGINT/SIGTERM are stop requests, served by `at_step_top` (a second one is the
    same request); a BlowUp ends the run "failed" with its message; any other exception drops
    the run's work directory, leaving the record as it was, and propagates. Afterwards `status`,
    `message` and `checkpoint` (the state of an interrupted run, or None) say how it ended,
    and signals are ignored until `release`, which the solver calls once its record is
    published.
    """

    def __init__(self, writer, checkpoint_every: int, t: float, step: int, bar=None):
        self.writer, self.checkpoint_every, self.bar = writer, checkpoint_every, bar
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
        # Until `release` (after the record is published), a signal cannot cut the
        # publishing short: a study's worker may send SIGTERM after its run was interrupted.
        self.stop.hold()
        if self.bar is not None:
            self.bar.close()
        if exc_type is None:
            return False
        if issubclass(exc_type, BlowUp):
            self.status, self.message = "failed", str(exc)
            return True
        self.writer.abandon()
        self.release()
        return False

    def release(self):
        """Give the signals back their handlers of before the loop (call once the record is
        published)."""
        self.stop.restore()

    def at_step_top(self, t: float, step: int, elapsed_s: float, state) -> bool:
        """Call at the top of a step, where the solver's state is whole (`state()` gives it).

        Publishes a periodic checkpoint when one is due; when a stop was requested, ends the
        run "interrupted" with the state as its checkpoint and returns True (leave the loop).
        """
        self.t, self.step = t, step
        if self.stop.requested:
            self.status = "interrupted"
            self.message = (f"{self.stop.signal_name} at t = {t:.6g} us, step {step}; "
                            "the record holds a checkpoint: the same command with --resume continues it")
            self.checkpoint = dict(state(), **self.writer.resume_marks())
            return True
        every = self.checkpoint_every
        if every > 0 and step > self.first_step and step % every == 0:
            self.writer.checkpoint(f"checkpoint at t = {t:.6g} us, step {step}; the run was going on",
                                   t, step, elapsed_s, dict(state(), **self.writer.resume_marks()))
        return False


def check_time_step(dt: float, dt_first: float, t: float, t_end: float, step: int, min_ratio: float,
                    max_steps: int, solver: str, culprit):
    """BlowUp when the time step has collapsed (README "When a run goes wrong"): not a positive
    finite number, below `min_ratio` (SOLVER.min_dt_ratio) of the first step's, or so small
    that t_end is more than `max_steps` (SOLVER.max_steps) such steps away. A run that would
    crawl for days towards its end time ends "failed" at once; `culprit()` names, only then,
    the particle or element that sets the step."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise BlowUp(f"time step {dt!r} at t = {t:.6g} us, step {step}; {culprit()}")
    if dt < min_ratio * dt_first:
        raise BlowUp(f"time step collapsed: {dt:.4g} us at t = {t:.6g} us (step {step}) is below {solver}.min_dt_ratio "
                     f"= {min_ratio:g} of the first step's {dt_first:.4g} us; {culprit()}")
    if (t_end - t) / dt > max_steps:
        raise BlowUp(f"time step collapsed: {dt:.4g} us at t = {t:.6g} us (step {step}) would take more than "
                     f"{solver}.max_steps = {max_steps} steps to reach t_end = {t_end:g} us; {culprit()}")

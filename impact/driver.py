"""One driver for every solver (design §3): the record writer and its lock, the output times,
resume and extension, the time loop's interrupt handling and final checkpoint, and the
summary every record shares. A solver supplies only what is its own, as a `SolverRun`.

    drive(case, out_dir, "sph", lambda: SPHRun(case), quiet=..., resume=..., ...)

The loop, at the top of every step t^n: serve a stop request or a periodic checkpoint
(once the state is whole), save the final-checkpoint candidate near the end, take one step
(`one_step`: the solver's top, the records the cadence asks at t^n, the checks and the energy
balance, the advance; True at the run's end), and advance the progress bar. The record is published with the method's summary fields and
the common ones below; the signals are given back once it is.
"""
from __future__ import annotations

import time
from typing import Callable, Protocol

from .case import Case
from .compiling import CompileWatch
from .host import check_memory
from .interrupt import TimeLoop, check_energy_drift, check_time_step
from .progress import advance, progress_bar
from .records import FinalCheckpoint, RunRecordWriter
from .schedule import TIME_EPS, OutputTimes
from .threads import ThreadGrant


class SolverRun(Protocol):
    """What a solver supplies to `drive`: one run of it on one case."""
    t: float                 # the time at the top of the current step, µs
    step_count: int          # steps taken
    dt_prev: float           # the last step's Δt

    def check_checkpoint(self, st: dict, where) -> None:
        """RecordError when a checkpoint's arrays do not fit this run."""

    def start(self) -> None:
        """Build the initial state."""

    def resume(self, st: dict) -> None:
        """Rebuild the state from a checkpoint."""

    def whole(self) -> bool:
        """Whether the state at this step top may be checkpointed (False before the first step)."""

    def checkpoint(self, times: OutputTimes) -> dict:
        """The state as the arrays and numbers of a checkpoint."""

    history_every: int       # a history row every this many steps (and at the snapshots and the end)

    def top(self) -> tuple[str, str] | None:
        """Steps 1–3 at t^n: the rates and v^n the records and the advance need. None, or
        (status, message) where the run ends here before taking a step (the Lagrangian FEM's
        first inverted element): the driver then writes its last row and snapshot."""

    def history_row(self, fresh: bool) -> dict:
        """The history row at t^n; `fresh`: a snapshot or the end is due (refresh what is
        otherwise refreshed every few steps)."""

    def snapshot(self) -> dict:
        """The snapshot at t^n: RunRecordWriter.add_snapshot's points, point_data, cells, cell_data."""

    def check(self) -> str | None:
        """BlowUp on an unsound state at t^n; a message where the run must end "failed" for a
        reason of its method's (the ALE's eroded mass); else None."""

    def energy_balance(self) -> tuple:
        """check_energy_drift's arguments at t^n: (total, initial, limit, key, t, culprit)."""

    def stable_step(self) -> tuple:
        """The stable Δt from t^n, the first step's (the collapse check's reference) and
        `culprit()`, the words naming what sets it (called only when the check fails)."""

    def advance(self, dt: float, t_next: float) -> None:
        """Steps 4–5: t^n to t^{n+1} = t_next over the driver's Δt (shortened to land on the
        output times)."""

    def energy(self) -> tuple[float, float]:
        """(the total energy now, its initial value or None)."""

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        """The method's own summary fields (impact/contract.py METHOD_FIELDS and more)."""

    def probes_summary(self) -> dict:
        """Per probe: its initial r0, z0 and how it is measured."""

    # Optional: `usable_threads(granted) -> int`, the threads it takes of a study's grant
    # (impact/threads.py); without it, all of them. `layer_summary() -> dict`, the bottom
    # layer's names, r0, z0 and how it is measured (impact/contract.py LAYER_QUANTITIES).


def drive(case: Case, out_dir, method: str, make: Callable[[], SolverRun], *, quiet: bool = False,
          resume: bool = False, checkpoint_every: int = 0, overwrite: bool = False) -> dict:
    """Run `make()` on `case` into the record `out_dir`; return its summary."""
    with CompileWatch(method.upper()) as compiles:
        return _drive(case, out_dir, method, make, compiles, quiet=quiet, resume=resume,
                      checkpoint_every=checkpoint_every, overwrite=overwrite)


def _drive(case, out_dir, method, make, compiles, *, quiet, resume, checkpoint_every, overwrite) -> dict:
    wall_start = time.perf_counter()
    check_memory(case, method)
    grant = ThreadGrant()
    run = make()
    grant.usable = getattr(run, "usable_threads", grant.usable)
    t_end = case[f"{method}.t_end"]
    snapshots = case[f"{method}.snapshots"]
    writer = RunRecordWriter(out_dir, method, case.name, case.hash(method), resume=resume, t_end=t_end,
                             overwrite=overwrite, check_checkpoint=run.check_checkpoint, snapshots=snapshots,
                             resolved_case=case.to_dict())
    writer.note(f"{'resume' if resume else 'start'}: {writer.command} on {writer.host}; case {case.name} "
                f"({case.source}), {method} to t_end = {t_end:g} us", echo=False)
    times = OutputTimes(t_end, snapshots)
    if resume:
        run.resume(writer.checkpoint_state)
        times.pending = writer.pending_snapshots     # rebuilt for this end (impact/schedule.py: continuation)
    else:
        run.start()
    final = FinalCheckpoint(writer, t_end)
    limits = (case[f"{method}.min_dt_ratio"], case[f"{method}.max_steps"], method)
    step0 = run.step_count
    loop_start = time.perf_counter()

    def state():
        # What a resume to another end must know (schedule.continuation): whether the end time
        # has shaped a step yet.
        return dict(run.checkpoint(times), end_shaped=times.end_has_shaped)

    with TimeLoop(writer, checkpoint_every, run.t, step0, None if quiet else progress_bar(t_end, method)) as loop:
        while not (run.whole() and loop.at_step_top(run.t, run.step_count, time.perf_counter() - wall_start,
                                                     state)):
            final.at_step_top(run.t, run.dt_prev, lambda: dict(state(), **writer.resume_marks())
                              if run.whole() else None)
            grant.apply()
            if one_step(run, times, writer, loop, limits, final.keep):
                break
            advance(loop.bar, run.t, run.step_count, run.dt_prev)
    return _finish(case, method, run, writer, loop, final, wall_start, loop_start, step0, resume, grant, compiles)


def one_step(run: SolverRun, times: OutputTimes, writer, loop: TimeLoop, limits: tuple, shaped_by_end=None) -> bool:
    """One step from t^n, the same for every solver (design §3): the solver's top (steps 1–3),
    then the records the cadence asks at t^n (a row every `history_every` steps and at each
    snapshot and the end; a snapshot at each snapshot time), the solver's checks and the
    energy balance (design §10), then the clock: the solver's stable Δt checked against
    collapse (`limits`: min_dt_ratio, max_steps and the solver's name, check_time_step),
    shortened to land on the next output time (`shaped_by_end()` when the end shapes it,
    before the advance changes the top state), and the advance to t^{n+1}. True, without
    advancing, when the run ends at t^n: its end time, a failure, or an ending of its
    method's (loop.status and loop.message say which)."""
    ending = run.top()
    t = run.t
    if ending is not None:
        loop.status, loop.message = ending
        writer.add_history(run.history_row(True))
        # Its last state is a snapshot, as a complete run's end time is.
        if not writer.snapshots or writer.snapshots[-1][0] < t - TIME_EPS:
            writer.add_snapshot(t, **run.snapshot())
        return True
    snap_now, last = times.snapshot_due(t), times.finished(t)
    if run.step_count % run.history_every == 0 or snap_now or last:
        writer.add_history(run.history_row(snap_now or last))
    if snap_now:
        writer.add_snapshot(t, **run.snapshot())
        times.snapshot_taken()
    failure = run.check()
    if failure is not None:
        loop.status, loop.message = "failed", failure
        return True
    check_energy_drift(*run.energy_balance())
    if last:
        return True
    dt, dt_first, culprit = run.stable_step()
    min_ratio, max_steps, solver = limits
    check_time_step(dt, dt_first, t, times.t_end, run.step_count, min_ratio, max_steps, solver, culprit)
    dt, t_next = times.step(t, dt)
    if times.shaped_by_end and shaped_by_end is not None:
        shaped_by_end()
    run.advance(dt, t_next)
    return False


def _finish(case, method, run, writer, loop, final, wall_start, loop_start, step0, resume, grant, compiles) -> dict:
    """Publish the record with its summary (the figure of merit included) and return it. A
    complete record keeps the final checkpoint, so it can be extended. The loop's seconds,
    and the rates made of them, leave out the compilation (impact/compiling.py)."""
    import numba

    now = time.perf_counter()
    wall_s = now - wall_start
    loop_s = now - loop_start - compiles.seconds(loop_start, now)
    status, message, checkpoint = loop.status, loop.message, loop.checkpoint
    t_end = case[f"{method}.t_end"]
    if status == "complete":
        message = f"reached t_end = {t_end} us in {run.step_count} steps"
        checkpoint = final.state()
    energy_now, energy0 = run.energy()
    extra = dict(run.summary(loop_s, wall_s, step0))
    extra.update({
        "resumed_from_step": step0 if resume else None,
        "signal": loop.signal_name or None,
        "energy_initial": energy0,
        "energy_final": energy_now,
        "energy_relative_error": (energy_now - energy0) / energy0 if energy0 else 0.0,
        "probes": run.probes_summary(),
        **({"layer": run.layer_summary()} if hasattr(run, "layer_summary") else {}),
        "resolved_case": case.to_dict(),
        "t_end": t_end,
        "compile_s": compiles.seconds(),
        "threads": numba.get_num_threads(),       # at the end (a study's grant may have changed it)
    })
    if grant.path:
        extra["thread_grants"] = grant.taken      # a study's grants, in order (impact/threads.py)
    if extra["compile_s"]:
        writer.note(f"compiled the {method.upper()} kernels in {extra['compile_s']:.1f} s (first run only; "
                    "`jetbench compile` does it ahead)", echo=False)
    try:
        writer.finish(status, message, run.t, run.step_count, wall_s, checkpoint_state=checkpoint, **extra)
    finally:
        loop.release()
    return dict(extra, status=status, message=message, t_reached=run.t, steps=run.step_count, wall_s=wall_s)

"""The times a run must land on exactly: its snapshots and its end (design §3).

Both solvers shorten their stable Δt to hit these instants, so snapshots and the last
history row sit at the requested times and two runs of a case share them.
"""
from __future__ import annotations

TIME_EPS = 1e-9  # µs; times closer than this are the same instant


def snapshot_times(snapshots, t_end: float) -> list[float]:
    """The snapshots a run to `t_end` takes: the case's times up to its end, and always the end
    itself, so every run that reaches its end time keeps its final state (a run shorter than
    the case's first frame included)."""
    kept = [t for t in sorted(snapshots) if t < t_end - TIME_EPS]
    return kept + [t_end]


class OutputTimes:
    def __init__(self, t_end: float, snapshots):
        self.t_end = t_end
        self.pending = snapshot_times(snapshots, t_end)
        self.targets = sorted(set(self.pending) | {t_end})
        # Whether the last `step` was shaped by the end time (shortened, halved or snapped to
        # it): from that step on, a run to a later end takes other steps. A record keeps the
        # state at the top of the first such step, so it can be extended (design §3).
        self.shaped_by_end = False
        # Whether any step so far was: a checkpoint after such a step continues only the run to
        # this end, as the steps of a run to another end differ from there (`continuation`).
        self.end_has_shaped = False

    def pending_after(self, snapshots, taken):
        """The snapshot times still to take when a record with the snapshots `taken` goes on
        under the snapshot list `snapshots` (a run extended to a later end time)."""
        last = max(taken, default=-float("inf"))
        return [t for t in snapshot_times(snapshots, self.t_end) if t > last + TIME_EPS]

    def snapshot_due(self, t: float) -> bool:
        return bool(self.pending) and abs(self.pending[0] - t) < TIME_EPS

    def snapshot_taken(self):
        self.pending.pop(0)

    def finished(self, t: float) -> bool:
        return t >= self.t_end - TIME_EPS

    def step(self, t: float, dt: float) -> tuple[float, float]:
        """(Δt, t + Δt) with Δt shortened to land exactly on the next target, the remainder
        split in two rather than leaving a sliver of a step."""
        target = next(tt for tt in self.targets if tt > t + TIME_EPS)
        remaining = target - t
        dt_free = dt
        if dt >= remaining:
            dt = remaining
        elif 2.0 * dt > remaining:
            dt = 0.5 * remaining
        t_next = target if abs(target - (t + dt)) < TIME_EPS else t + dt
        self.shaped_by_end = abs(target - self.t_end) < TIME_EPS and (dt != dt_free or t_next != t + dt)
        self.end_has_shaped = self.end_has_shaped or self.shaped_by_end
        return dt, t_next


def continuation(*, t_state: float, old_end: float, old_snapshots, new_end: float, new_snapshots, taken,
                 end_shaped: bool | None, extending: bool) -> list[float]:
    """The snapshot times still to take when a record checkpointed at the step top `t_state`,
    of a run to `old_end` under the case's `old_snapshots` that has taken the snapshots `taken`,
    goes on as a run to `new_end` under `new_snapshots` (design §10): the same list as a
    checkpoint of that run would hold, so the record equals one run to `new_end` byte for byte.
    ValueError, one line, where it cannot:
    - `new_end` before the checkpoint (at it, the run only writes its end);
    - the steps to `t_state` were shaped by `old_end` (`end_shaped`, OutputTimes.end_has_shaped)
      and a run to `new_end` does not land there: its steps differ from there on (an extension
      starts from the top of the first such step, `extending`, so its steps are never shaped);
    - the two snapshot lists differ up to the earlier end: the steps hit other instants;
    - the record's snapshots before `t_state` are not the ones a run to `new_end` takes."""
    if new_end < t_state - TIME_EPS:
        raise ValueError(f"the end time {new_end:g} us is before the checkpoint's t = {t_state:g} us")
    new_times = snapshot_times(new_snapshots, new_end)
    if not extending and abs(new_end - old_end) > TIME_EPS and not any(abs(t - old_end) < TIME_EPS for t in new_times):
        if end_shaped is None:
            raise ValueError(f"its checkpoint does not say whether its steps were shaped by its end time "
                             f"{old_end:g} us (written by an older version); --resume alone continues it to "
                             f"{old_end:g} us, and --resume --t-end {new_end:g} then extends it")
        if end_shaped:
            raise ValueError(f"its last steps before t = {t_state:g} us were shortened to land on its end time "
                             f"{old_end:g} us, which a run to {new_end:g} us does not take; --resume alone "
                             f"continues it to {old_end:g} us, and --resume --t-end {new_end:g} then extends it")
    upto = min(old_end, new_end) + TIME_EPS
    old_in = [float(t) for t in sorted(old_snapshots) if t <= upto]
    new_in = [float(t) for t in sorted(new_snapshots) if t <= upto]
    if len(old_in) != len(new_in) or any(abs(a - b) > TIME_EPS for a, b in zip(old_in, new_in)):
        raise ValueError(f"its snapshot times up to {upto - TIME_EPS:g} us were {old_in}, and are {new_in} now; "
                         "give the snapshot times of the first run (--set ...snapshots=[...])")
    before = [t for t in new_times if t < t_state - TIME_EPS]
    if len(before) != len(taken) or any(abs(a - b) > TIME_EPS for a, b in zip(before, taken)):
        raise ValueError(f"it holds snapshots at {list(taken)} us before t = {t_state:g} us, where a run to "
                         f"{new_end:g} us takes {before}")
    return new_times[len(before):]

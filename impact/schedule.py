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
        return dt, t_next

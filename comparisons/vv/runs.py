"""Run records as comparisons read them (design §6): a finished, validated record with its
history and a label, and the FEM levels ordered finest first."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from impact.contract import FINISHED_STATUSES, RecordError
from impact.reading import check_snapshots, read_history, read_snapshots, read_summary

from .quantities import spacing_of


@dataclasses.dataclass
class Run:
    label: str
    method: str
    path: Path
    summary: dict
    history: object
    resolution: int | None

    @property
    def snapshots(self):
        return read_snapshots(self.path)     # every listed file exists (load_run checked)


def load_run(path, expected_method=None) -> Run:
    path = Path(path)
    summary = read_summary(path)
    if expected_method and summary["method"] != expected_method:
        raise RecordError(f"{path}: a {summary['method']} record where a {expected_method} record was expected")
    if summary["status"] not in FINISHED_STATUSES:
        raise RecordError(f"{path}: status {summary['status']!r} ({summary['message']}); a comparison needs a "
                          f"finished run ({' or '.join(FINISHED_STATUSES)}): resume it (--resume) or run it again")
    # Validated: a gate is never computed on part of a run, nor a figure drawn without a line.
    history = read_history(path, summary)
    check_snapshots(path)
    resolution = None
    if summary["method"] == "sph":
        resolution = summary.get("resolved_case", {}).get("values", {}).get("sph.resolution", 1)
        if not isinstance(resolution, int) or isinstance(resolution, bool):
            raise RecordError(f"{path}: damaged summary: its resolved case's sph.resolution is {resolution!r}, "
                              "not a whole number")
        # (Records from before sph.geometry are 3D.)
        rz = summary.get("geometry", "3d") == "axisymmetric"
        label = f"SPH{' r-z' if rz else ''} res {resolution} ({summary.get('n_particles', '?')} particles)"
    else:
        label = f"FEM ({summary.get('n_elements', '?')} elements)"
    return Run(label, summary["method"], path, summary, history, resolution)


def fem_levels(runs) -> list:
    """The FEM runs, finest mesh first: the first is the reference the SPH is compared with."""
    return sorted((r for r in runs if r.method == "fem"), key=lambda r: spacing_of(r.summary))

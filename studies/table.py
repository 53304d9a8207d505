"""study.csv: one row per run of a study, read off its record (and its task's costs)."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from comparisons.vv.quantities import spacing_of, value_at
from impact.contract import FINISHED_STATUSES, RecordError
from impact.reading import read_history, read_summary

from .execute import record_dir


def rows(study, out: Path, tasks: dict) -> list[dict]:
    """The table's rows, in the study's run order: solver, status, record, the one-at-a-time
    row's name ("" for the factorial), the ensemble member (0: none), one column per factor and per key a row changes (""
    where the run keeps the base case's value), spacing, costs (task wall and CPU seconds, peak memory; the solver's own wall
    seconds), the energy error and every metric at the metric time."""
    out_rows = []
    factor_keys = key_columns(study)
    for spec in study.runs():
        rec = record_dir(out, spec)
        task = tasks.get(f"{spec.solver}/{spec.run_id}", {})
        row = {"solver": spec.solver, "status": None, "record": str(rec.relative_to(out)), "row": spec.row,
               "member": spec.member}
        levels = dict(spec.levels)
        row.update({k: levels.get(k, "") for k in factor_keys})
        try:
            s = read_summary(rec)
            h = read_history(rec, s if s["status"] in FINISHED_STATUSES else None)
        except (RecordError, OSError, ValueError):
            s, h = None, None
        if s is None:
            row["status"] = task.get("outcome", "not run") if task.get("outcome") != "recorded" else "unreadable"
            row["message"] = task.get("error") or task.get("stderr", "")[-300:]
            out_rows.append(row)
            continue
        row["status"] = s["status"]
        row["spacing_cm"] = spacing_of(s) if (s["method"] == "sph" or s.get("element_size")) else math.nan
        row["t_reached_us"] = s["t_reached"]
        row["steps"] = s["steps"]
        # Summed over a resumed run's sittings (execute.py: with_earlier_sittings); not known
        # (NaN) where an earlier sitting's cost was not kept, or for a record resumed before
        # the sittings were counted.
        whole = not s.get("resumed_from_step") or isinstance(task.get("sittings"), int)
        row["wall_s"] = _number(task.get("wall_s")) if whole else math.nan
        row["cpu_s"] = _number(task.get("cpu_s")) if whole else math.nan
        row["peak_rss_mb"] = task.get("peak_rss_mb", math.nan)
        row["solver_wall_s"] = s["wall_s"]
        row["energy_relative_error"] = s.get("energy_relative_error", math.nan)
        t_metric = study.metric_time if study.metric_time is not None else s["resolved_case"]["values"][
            f"{spec.solver}.t_end"]
        for m in study.metrics:
            try:
                row[m] = value_at(h, m, t_metric)
            except ValueError:
                row[m] = math.nan        # the run ended before the metric time
        row["message"] = s.get("message", "")
        out_rows.append(row)
    return out_rows


def _number(value) -> float:
    return math.nan if value is None else float(value)


def key_columns(study) -> list[str]:
    """The factors' keys, then the keys only the one-at-a-time rows change."""
    keys = [k for k, _ in study.factors]
    for _, changes in study.one_at_a_time:
        keys += [k for k, _ in changes if k not in keys]
    return keys


def write(study, out: Path, tasks: dict) -> Path:
    table = rows(study, out, tasks)
    columns = ["solver", "status", "record", "row", "member", *key_columns(study), "spacing_cm", "t_reached_us", "steps",
               "wall_s", "cpu_s", "peak_rss_mb", "solver_wall_s", "energy_relative_error", *study.metrics, "message"]
    path = out / "study.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in table:
            w.writerow({c: r.get(c, "") for c in columns})
    meta = {"name": study.name, "study_file": str(study.path), "base": str(study.base),
            "solvers": list(study.solvers), "t_end": study.t_end, "metrics": list(study.metrics),
            "metric_time_us": study.metric_time, "factors": {k: list(v) for k, v in study.factors},
            "one_at_a_time": {name: dict(changes) for name, changes in study.one_at_a_time},
            "ensemble": {"members": study.members, "perturbation": study.perturbation} if study.members else None,
            "controls": {name: entry for name, entry in study.controls},
            # The records the table holds, one per row: readers check the table against it
            # (comparisons/report/study_section.py: load), so a row deleted or added by hand is found.
            "records": [r.get("record", "") for r in table]}
    (out / "study.json").write_text(json.dumps(meta, indent=1, default=str) + "\n")
    return path

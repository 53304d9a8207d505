"""Run a study on Dask distributed (SPEC §8): plan what is stale, submit one task per run,
write each record under OUT/runs/<solver>/<run id>/ as it comes back, then the table.

Caching: a record with the same case hash and the same code (the fingerprint of its
solver's sources and libraries, studies/worker.py: source_fingerprint, kept beside the record
in STAMP) is reused when it ended (complete, failed, element_inverted) at the study's end
time, extended when it is complete at an earlier one, and resumed when it was interrupted;
anything else runs again. A task whose worker dies is retried by Dask; a run that still does
not come back is marked "lost" in the table, and the others go on.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

from impact.records import RecordError, read_summary
from impact.schedule import TIME_EPS

from .spec import Study
from .worker import pack, run_solver, source_fingerprint, unpack

ENDED = {"complete", "failed", "element_inverted"}
STAMP = "study_run.json"     # beside a record: the fingerprint of the code that made it


def record_dir(out: Path, spec) -> Path:
    return out / "runs" / spec.solver / spec.run_id


def plan(study: Study, out: Path):
    """[(spec, action, reason, case)] with action in run | resume | reuse, and the resolved case."""
    source = {solver: source_fingerprint(solver) for solver in study.solvers}
    out_plan = []
    for spec in study.runs():
        rec = record_dir(out, spec)
        case = study.case_of(spec)
        want = case.hash(spec.solver)
        try:
            s = read_summary(rec)
            made_by = json.loads((rec / STAMP).read_text()).get("source")
        except (RecordError, OSError, ValueError):
            out_plan.append((spec, "run", "no record", case))
            continue
        t_end = case[f"{spec.solver}.t_end"]
        # The case hash leaves out the end time (a record can be extended): compare it apart.
        ends_at = s.get("t_end", s.get("t_reached"))
        if s.get("case_hash") != want:
            out_plan.append((spec, "run", "case changed", case))
        elif made_by != source[spec.solver]:
            out_plan.append((spec, "run", f"code {made_by} → {source[spec.solver]}", case))
        elif s.get("status") == "complete" and ends_at is not None and abs(ends_at - t_end) > TIME_EPS:
            if ends_at < t_end and (rec / "checkpoint.npz").exists():
                out_plan.append((spec, "resume", f"extend {ends_at:g} → {t_end:g} us", case))
            else:
                out_plan.append((spec, "run", f"end time {ends_at:g} → {t_end:g} us", case))
        elif s.get("status") in ENDED:
            out_plan.append((spec, "reuse", s["status"], case))
        elif s.get("status") == "interrupted" and (rec / "checkpoint.npz").exists():
            out_plan.append((spec, "resume", "interrupted", case))
        else:
            out_plan.append((spec, "run", f"status {s.get('status')}", case))
    return out_plan


def _cluster(scheduler, workers):
    """A client on the given scheduler, or on a LocalCluster of worker processes (one thread
    each) sized to the machine's cores."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n = workers or cores
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=40)
    return Client(cluster), cluster


def _worker_deaths(keys, dask_scheduler=None):
    """On the scheduler: {key: workers that died while running it} for the keys it holds."""
    return {k: int(dask_scheduler.tasks[k].suspicious) for k in keys if k in dask_scheduler.tasks}


def _cost_rank(case, solver) -> int:
    """A priority that starts the most expensive runs first (a shorter makespan): work grows
    about as resolution⁴ (SPH: particles × steps) and as (1/element size)³ (FEM)."""
    if solver == "sph":
        return int(case["sph.resolution"] ** 4)
    return int((0.01 * case["fem.refine"] / case["fem.element_size"]) ** 3 * 16)


def _write_record(blob: bytes, rec: Path, source: str):
    """Replace rec by the record in blob (and its STAMP): unpacked beside it, then renamed
    over it."""
    tmp = rec.with_name(rec.name + ".incoming")
    shutil.rmtree(tmp, ignore_errors=True)
    unpack(blob, tmp)
    (tmp / STAMP).write_text(json.dumps({"source": source}) + "\n")
    old = rec.with_name(rec.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if rec.exists():
        rec.rename(old)
    tmp.rename(rec)
    shutil.rmtree(old, ignore_errors=True)


def execute(study: Study, out, scheduler=None, workers=None, quiet=False) -> dict:
    """Run what the plan says; returns {run_id: task outcome} and writes OUT/tasks.json."""
    from distributed import as_completed

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    steps = plan(study, out)
    tasks_path = out / "tasks.json"
    tasks = json.loads(tasks_path.read_text()) if tasks_path.exists() else {}
    todo = [(spec, action, case) for spec, action, _, case in steps if action != "reuse"]
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr))
    say(f"study {study.name}: {len(steps)} runs, {len(steps) - len(todo)} reused, "
        f"{sum(a == 'resume' for _, a, _ in todo)} to resume, {sum(a == 'run' for _, a, _ in todo)} to run")
    start = time.perf_counter()
    if todo:
        client, cluster = _cluster(scheduler, workers)
        try:
            say(f"dashboard: {client.dashboard_link}")
            futures = {}
            for spec, action, case in todo:
                rec = record_dir(out, spec)
                blob = pack(rec) if action == "resume" else None
                fut = client.submit(run_solver, spec.solver, study.base.stem, study.base_text, spec.set_args(), blob,
                                    key=f"{spec.solver}-{spec.run_id}-{time.time_ns()}", pure=False, retries=1,
                                    priority=_cost_rank(case, spec.solver))
                futures[fut] = spec
            bar = None
            if not quiet:
                from tqdm import tqdm
                bar = tqdm(total=len(futures), desc="runs", unit="run", file=sys.stderr)
            for fut in as_completed(futures):
                spec = futures[fut]
                key = f"{spec.solver}/{spec.run_id}"
                try:
                    res = fut.result()
                except Exception as exc:   # KilledWorker after the retries, a lost connection…
                    tasks[key] = {"outcome": "lost", "error": f"{type(exc).__name__}: {exc}"}
                else:
                    blob = res.pop("record")
                    if blob is not None:
                        _write_record(blob, record_dir(out, spec), res["source"])
                    tasks[key] = dict(res, outcome="recorded" if blob is not None else "no record")
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
            # How many workers died under each task (the scheduler's count): 1 or more means
            # Dask ran it again elsewhere.
            keys = {f.key: f"{spec.solver}/{spec.run_id}" for f, spec in futures.items()}
            try:
                deaths = client.run_on_scheduler(_worker_deaths, list(keys))
            except Exception:   # an older scheduler without the count: say nothing
                deaths = {}
            for k, n in deaths.items():
                if keys[k] in tasks:
                    tasks[keys[k]]["worker_deaths"] = n
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    wall = time.perf_counter() - start
    tasks_path.write_text(json.dumps(tasks, indent=1) + "\n")
    return {"wall_s": wall, "ran": len(todo), "reused": len(steps) - len(todo), "tasks": tasks}

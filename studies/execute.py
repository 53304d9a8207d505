"""Run a study on Dask distributed (design §8): plan what is stale, submit one task per run,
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
import signal
import sys
import threading
import time
from pathlib import Path

from impact.contract import ENDED_STATUSES, RecordError, is_count, is_nonnegative, optional
from impact.host import estimated_cpu_s
from impact.interrupt import StopRequest
from impact.out_dir import inspect_out, RecordLock, recover_temporaries, replace_directory, temporary_name
from impact.reading import read_summary
from impact.schedule import TIME_EPS

from .spec import Study, StudyError
from .worker import pack, run_solver, source_fingerprint, unpack

ENDED = set(ENDED_STATUSES)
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


# An --out a study may use: new, empty, or one a study wrote (its marker, or the files of an
# older version's study).
STUDY_MARKER = ".jetbench-study"


def marker_study(out: Path) -> str | None:
    """The study name in `out`'s marker (STUDY_MARKER, written by claim_out), or None when there is
    no marker this program wrote (none, a link, or text that is not one)."""
    marker = out / STUDY_MARKER
    if marker.is_symlink() or not marker.is_file():
        return None
    try:
        name = json.loads(marker.read_text()).get("study")
    except (OSError, ValueError, AttributeError):
        return None
    return name if isinstance(name, str) else None


def claim_out(out: Path, name: str):
    """Make `out` this study's directory, or StudyError when it is a directory (or file) that
    this study did not write: only the marker a study writes makes a directory a study's (a
    user's tasks.json or study.csv does not), and a study's directory is another study's to
    keep. Nothing of a user's, or of another study's, is written over."""
    allowed = f"allowed: a new path, an empty directory or study {name!r}'s own directory"
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise StudyError(f"--out {out} is {'a symbolic link' if out.is_symlink() else 'a file'}; nothing was "
                         f"written; {allowed}")
    if out.is_dir() and any(out.iterdir()):
        owner = marker_study(out)
        if owner is None:
            shown = ", ".join(sorted(p.name for p in out.iterdir())[:5])
            raise StudyError(f"--out {out} is a directory that no study wrote (it holds {shown}); nothing was "
                             f"written; {allowed}")
        if owner != name:
            raise StudyError(f"--out {out} is study {owner!r}'s directory; nothing was written; {allowed}")
        return
    out.mkdir(parents=True, exist_ok=True)
    write_atomically(out / STUDY_MARKER, json.dumps({"study": name}) + "\n")


def write_atomically(path: Path, text: str):
    """Write `text` to `path` through a sibling temporary and a rename, so that a reader (or a
    run killed mid-write) sees the old file or the new one, never a part."""
    tmp = path.with_name(f".{path.name}.jetbench-partial-{os.getpid()}")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost")
PLAIN_PROTOCOLS = ("tcp", "ws", "ucx")


def scheduler_warning(address: str) -> str | None:
    """A warning for a plain-TCP scheduler outside the loopback range: its traffic is neither
    encrypted nor authenticated, so whoever reaches it can run code on its workers, and on
    this client through the pickled results it sends back."""
    import ipaddress

    from distributed.comm import parse_address, parse_host_port

    try:
        protocol, location = parse_address(address)
        host = parse_host_port(location, default_port=8786)[0].strip("[]")
    except (ValueError, TypeError):
        return None       # not an address: Dask refuses it, and the study says so
    if protocol not in PLAIN_PROTOCOLS:
        return None       # tls://, or a scheme Dask will refuse on its own
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host.lower() in LOOPBACK_NAMES
    if loopback:
        return None
    return (f"warning: {address} is a plain {protocol}:// scheduler, unencrypted and unauthenticated: anyone who "
            "can reach it can run code on its workers, and on this machine through the results it sends back; "
            "use a tls:// address with --tls-ca-file/--tls-cert/--tls-key or --security FILE (README \"Studies "
            "on Dask\")")


def _dotted(tree: dict, prefix: str = "") -> dict:
    """{"a": {"b": 1}} → {"a.b": 1}: the form dask.config.set takes without replacing
    whole sections."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_dotted(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def security_of(tls_ca_file=None, tls_cert=None, tls_key=None, config_file=None):
    """distributed.Security from TLS files, or from a Dask configuration file (YAML holding
    distributed.comm.tls.*), or None for neither."""
    from distributed import Security

    if config_file:
        import dask.config
        import yaml

        try:
            loaded = yaml.safe_load(Path(config_file).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise StudyError(f"--security {config_file}: cannot be read as YAML ({exc.__class__.__name__}: {exc})") from None
        if not isinstance(loaded, dict):
            raise StudyError(f"--security {config_file}: not a Dask configuration (a YAML mapping)")
        # Security() reads the configuration when it is made: set the file's keys only for that.
        with dask.config.set(_dotted(loaded)):
            return Security()
    if tls_ca_file or tls_cert or tls_key:
        missing = [f for f, v in (("--tls-ca-file", tls_ca_file), ("--tls-cert", tls_cert), ("--tls-key", tls_key))
                   if not v]
        if missing:
            raise StudyError(f"TLS needs --tls-ca-file, --tls-cert and --tls-key together; missing {', '.join(missing)}")
        for flag, path in (("--tls-ca-file", tls_ca_file), ("--tls-cert", tls_cert), ("--tls-key", tls_key)):
            if not Path(path).is_file():
                raise StudyError(f"{flag} {path}: no such file")
        return Security(tls_ca_file=tls_ca_file, tls_client_cert=tls_cert, tls_client_key=tls_key,
                        require_encryption=True)
    return None


# How long a client waits for a --scheduler to answer before the study gives up (exit 2).
CONNECT_TIMEOUT_S = 10.0


def _cluster(scheduler, workers, security=None, connect_timeout=CONNECT_TIMEOUT_S):
    """A client on the given scheduler, or on a LocalCluster of worker processes (one thread
    each) sized to the machine's cores, listening on the loopback interface only."""
    from distributed import Client, LocalCluster

    if scheduler:
        # Plain tcp:// outside the loopback is neither encrypted nor authenticated whatever
        # --security holds (a security file without TLS does not make it so): always said.
        warning = scheduler_warning(scheduler)
        if warning:
            print(warning, file=sys.stderr)
        return _connect(Client, scheduler, security, connect_timeout), None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n = workers or cores
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", silence_logs=40)
    return Client(cluster), cluster


def _connect(Client, scheduler, security, timeout_s):
    """A Client on `scheduler` within `timeout_s` for the whole handshake, not only the TCP
    connect: a peer that accepts and never answers, or answers what is not Dask's protocol (an
    HTTP service), is a StudyError naming it, never a hang or a MemoryError. The attempt runs
    in a daemon thread, which an unanswered handshake leaves behind as the study exits."""
    import threading

    box = {}

    def attempt():
        try:
            box["client"] = Client(scheduler, timeout=f"{timeout_s}s", security=security)
        except BaseException as exc:      # MemoryError from a non-Dask reply among them
            box["error"] = exc

    thread = threading.Thread(target=attempt, name="jetbench-connect", daemon=True)
    thread.start()
    thread.join(timeout_s + HANDSHAKE_GRACE_S)
    if thread.is_alive():
        raise StudyError(f"--scheduler {scheduler}: no Dask scheduler answered within {timeout_s:g} s (the "
                         "connection was taken but the handshake never completed); nothing was run")
    exc = box.get("error")
    if exc is None:
        return box["client"]
    if isinstance(exc, (OSError, TimeoutError, ValueError, TypeError)):
        raise StudyError(f"--scheduler {scheduler}: cannot connect ({exc.__class__.__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None
    raise StudyError(f"--scheduler {scheduler}: the peer there is not a Dask scheduler (its answer could not be "
                     f"read as Dask's protocol: {exc.__class__.__name__}); nothing was run") from None


# Past --connect-timeout, the seconds the handshake may still take before the study gives up on
# it (Dask's own timeout usually answers first).
HANDSHAKE_GRACE_S = 3.0


def _worker_deaths(keys, dask_scheduler=None):
    """On the scheduler: {key: workers that died while running it} for the keys it holds."""
    return {k: int(dask_scheduler.tasks[k].suspicious) for k in keys if k in dask_scheduler.tasks}


def expected_cpu_s(case, solver, measured: dict | None) -> float:
    """What a run will cost, to start the longest first (design §3, "Scheduling"): the CPU
    seconds its last run under this study measured (tasks.json, the same run id: the same
    case), scaled to this end time, else the solver's estimate (impact/host.py)."""
    if measured and measured.get("cpu_s") and measured.get("t_reached"):
        return float(measured["cpu_s"]) * case[f"{solver}.t_end"] / float(measured["t_reached"])
    return estimated_cpu_s(case, solver)


def _measured(out, spec, tasks) -> dict | None:
    """The last run of this run id under the study: its task's CPU seconds and the time its
    record reached, or None."""
    task = tasks.get(f"{spec.solver}/{spec.run_id}") or {}
    if not task.get("cpu_s"):
        return None
    try:
        t_reached = task.get("t_reached") or read_summary(record_dir(out, spec))["t_reached"]
    except (RecordError, OSError, ValueError, KeyError):
        return None
    return {"cpu_s": task["cpu_s"], "t_reached": t_reached}


def _priority(seconds: float) -> int:
    """Dask's priority (higher first) from expected CPU seconds, to the millisecond."""
    return int(round(1000.0 * seconds))


def _write_record(blob: bytes, rec: Path, source: str):
    """Replace rec by the record in blob (and its STAMP): unpacked into this process's own
    temporary beside it, then published over it as a run publishes its record
    (impact.records: replace_directory, which names and recovers the temporaries)."""
    recover_temporaries(rec)
    inspect_out(rec)      # a study replaces only a record (or nothing)
    tmp = temporary_name(rec, "partial")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        unpack(blob, tmp)
        (tmp / STAMP).write_text(json.dumps({"source": source}) + "\n")
        replace_directory(tmp, rec)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _ignoring_sigint(start):
    """`start()` with SIGINT ignored: the worker processes it starts inherit that, so a Ctrl-C
    at the terminal reaches this client (and the solvers, which take it as a stop request)
    and not the Dask workers, which would die with a traceback each."""
    if threading.current_thread() is not threading.main_thread():
        return start()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return start()
    finally:
        signal.signal(signal.SIGINT, previous)


# What a task entry's fields must be, where present (read_tasks): what _run_tasks and the
# worker (studies/worker.py: run_solver) write, and what the plan, the table and the summary
# lines read. Unknown fields are kept and read by nobody.
TASK_OUTCOMES = ("recorded", "no record", "not started", "lost")
TASK_FIELDS = {
    "outcome": lambda v: v in TASK_OUTCOMES, "cpu_s": optional(is_nonnegative), "wall_s": optional(is_nonnegative),
    "peak_rss_mb": is_nonnegative, "t_reached": is_nonnegative,
    "worker_deaths": is_count, "threads": is_count, "threads_most": is_count,
    "returncode": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "sittings": lambda v: is_count(v) or isinstance(v, str),
    "stderr": lambda v: isinstance(v, str), "error": lambda v: isinstance(v, str),
    "host": lambda v: isinstance(v, str), "source": lambda v: isinstance(v, str),
    "status": lambda v: isinstance(v, str), "not_started": lambda v: isinstance(v, bool),
}


def read_tasks(path: Path) -> dict:
    """OUT/tasks.json, checked: {"solver/run_id": {outcome, ...}}, {} when there is none yet.
    Anything else (cut, not JSON, another shape) is a StudyError naming the file; nothing is
    run and nothing written (the records it describes are kept)."""
    if not path.exists():
        return {}
    try:
        tasks = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise StudyError(f"{path} is damaged ({exc.__class__.__name__}: {exc}); nothing was run or written; "
                         "allowed: the task list a study wrote (move it away to start a new one: the records "
                         "are kept and reused)") from None
    bad = None if isinstance(tasks, dict) else "not a JSON object"
    if bad is None:
        bad = next((f"entry {k!r} is {type(v).__name__}" for k, v in tasks.items() if not isinstance(v, dict)), None)
    if bad is None:
        bad = next((f"entry {k!r} has {f} = {json.dumps(v)[:40]}" for k, task in tasks.items()
                    for f, v in task.items() if f in TASK_FIELDS and not TASK_FIELDS[f](v)), None)
    if bad:
        raise StudyError(f"{path} is not a study's task list ({bad}); nothing was run or written; allowed: the "
                         "task list a study wrote (move it away to start a new one: the records are kept and reused)")
    return tasks


def execute(study: Study, out, scheduler=None, workers=None, quiet=False, security=None,
            connect_timeout=CONNECT_TIMEOUT_S) -> dict:
    """Run what the plan says; returns {run_id: task outcome} and writes OUT/tasks.json. One
    study at a time writes OUT (a RecordLock on it). A SIGINT or SIGTERM stops the study: the
    result's `signal` names it, and the records of the interrupted runs keep their
    checkpoints, so running the study again resumes them."""
    out = Path(out).absolute()
    claim_out(out, study.name)
    try:
        lock = RecordLock(out)
    except RecordError as exc:
        raise StudyError(str(exc).replace("by another run", "by another study")) from None
    try:
        return _execute(study, out, scheduler, workers, quiet, security, connect_timeout)
    finally:
        lock.release()


def _execute(study, out, scheduler, workers, quiet, security, connect_timeout):
    steps = plan(study, out)
    tasks_path = out / "tasks.json"
    tasks = read_tasks(tasks_path)
    todo = [(spec, action, case) for spec, action, _, case in steps if action != "reuse"]
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr))
    say(f"study {study.name}: {len(steps)} runs, {len(steps) - len(todo)} reused, "
        f"{sum(a == 'resume' for _, a, _ in todo)} to resume, {sum(a == 'run' for _, a, _ in todo)} to run")
    start = time.perf_counter()
    # SIGINT/SIGTERM ask the study to stop (served by _run_tasks); a second Ctrl-C abandons
    # the runs in flight (KeyboardInterrupt), as it aborts a run.
    stop = StopRequest()
    if todo:
        client, cluster = _ignoring_sigint(lambda: _cluster(scheduler, workers, security, connect_timeout))
        try:
            with stop:
                _run_tasks(client, study, out, todo, tasks, stop, quiet, say)
        except KeyboardInterrupt:
            stop.signum = signal.SIGINT
            say("study: a second Ctrl-C; the runs in flight are abandoned (their records on disk are as they were)")
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    wall = time.perf_counter() - start
    write_atomically(tasks_path, json.dumps(tasks, indent=1) + "\n")
    return {"wall_s": wall, "ran": len(todo), "reused": len(steps) - len(todo), "tasks": tasks,
            "signal": signal.Signals(stop.signum).name if stop.signum else None}


def with_earlier_sittings(res: dict, earlier: dict | None) -> dict:
    """A resumed run's task entry: its wall and CPU seconds summed over every sitting, so that a
    record's cost is the whole run's (the record's own wall_s is summed the same way,
    impact/records.py). Where an earlier sitting's cost was not kept, `cpu_s` and `wall_s` are
    None (not known) and `sittings` says so, never the last sitting's alone."""
    out = dict(res)
    known = bool(earlier) and earlier.get("outcome") == "recorded" and earlier.get("cpu_s") is not None \
        and earlier.get("wall_s") is not None and isinstance(earlier.get("sittings", 1), int)
    if known:
        out["cpu_s"] = float(earlier["cpu_s"]) + float(res["cpu_s"])
        out["wall_s"] = float(earlier["wall_s"]) + float(res["wall_s"])
        out["sittings"] = int(earlier.get("sittings", 1)) + 1
    else:
        out["cpu_s"] = out["wall_s"] = None
        out["sittings"] = "earlier sittings' cost not kept"
    return out


def _run_tasks(client, study, out, todo, tasks, stop, quiet, say):
    """Submit the runs, write each record as it comes back; on a stop request, tell the
    workers (a Dask Event the tasks poll) and collect what the interrupted runs send back."""
    from distributed import Event
    from distributed import wait as distributed_wait

    stop_name = f"jetbench-stop-{os.getpid()}-{time.time_ns()}"
    stop_event = Event(stop_name, client=client)
    say(f"dashboard: {client.dashboard_link}")
    futures = {}
    actions = {}
    # Submitted longest first, as well as prioritised so: the scheduler hands a task to an idle
    # worker as soon as it is submitted, before a longer one submitted after it is known.
    costs = [expected_cpu_s(case, spec.solver, _measured(out, spec, tasks)) for spec, _, case in todo]
    for cost, (spec, action, case) in sorted(zip(costs, todo), key=lambda item: -item[0]):
        rec = record_dir(out, spec)
        blob = pack(rec) if action == "resume" else None
        actions[spec.run_id] = action
        fut = client.submit(run_solver, spec.solver, study.base.stem, study.base_text, spec.set_args(), blob,
                            stop_event=stop_name, key=f"{spec.solver}-{spec.run_id}-{time.time_ns()}", pure=False,
                            retries=1, priority=_priority(cost))
        futures[fut] = spec
    bar = None
    if not quiet:
        from tqdm import tqdm
        bar = tqdm(total=len(futures), desc="runs", unit="run", file=sys.stderr)
    pending = set(futures)
    told = False
    while pending:
        if stop.signum is not None and not told:
            stop_event.set()
            told = True
            say(f"study: {signal.Signals(stop.signum).name}; interrupting the runs in flight (their checkpoints are "
                "kept), starting no more")
        done = [f for f in pending if f.done()]
        if not done:
            # Wakes at the first run to finish, or after 0.2 s to look at the stop request.
            try:
                distributed_wait(list(pending), timeout=0.2, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            continue
        for fut in done:
            pending.discard(fut)
            spec = futures[fut]
            key = f"{spec.solver}/{spec.run_id}"
            try:
                res = fut.result()
            except Exception as exc:   # KilledWorker after the retries, a lost connection…
                tasks[key] = {"outcome": "lost", "error": f"{type(exc).__name__}: {exc}"}
            else:
                blob = res.pop("record")
                if res.get("not_started"):
                    tasks[key] = dict(res, outcome="not started")
                else:
                    if blob is not None:
                        _write_record(blob, record_dir(out, spec), res["source"])
                        # The record says how the run ended: a run stopped by the study may
                        # still be killed by the SIGTERM sent after it published its record.
                        done_summary = read_summary(record_dir(out, spec))
                        res["status"], res["t_reached"] = done_summary["status"], done_summary["t_reached"]
                    if actions[spec.run_id] == "resume":
                        res = with_earlier_sittings(res, tasks.get(key))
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

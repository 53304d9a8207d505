"""The task a Dask worker runs: one solver process on a case sent as text, its record sent
back as bytes, so workers need no shared file system (and no checkout: `jetbench` installed)."""
from __future__ import annotations

import io
import os
import signal
import socket
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from impact.provenance import installed_version
from impact.solvers import SOLVERS
from impact.threads import GRANT_ENV, LISTENING_SUFFIX

def source_fingerprint(solver: str) -> str:
    """A hash of the code a solver's record depends on: the Python files of impact/ and of
    the solver's package, and the versions of Python and of its numerical libraries. A study
    reuses a record only under the same fingerprint, so a change to the report, the studies
    or another solver reruns nothing, and a change to this solver's code reruns its runs."""
    import hashlib
    import importlib.util
    import platform

    digest = hashlib.sha256(platform.python_version().encode())
    for package in ("impact", SOLVERS[solver].package):
        folder = Path(importlib.util.find_spec(package).origin).parent
        for path in sorted(folder.glob("*.py")):
            digest.update(f"{package}/{path.name}\0".encode())
            digest.update(path.read_bytes())
    for lib in SOLVERS[solver].libraries:
        version = installed_version(lib)
        digest.update((f"{lib}=={version}\0" if version else f"{lib} absent\0").encode())
    return digest.hexdigest()[:16]


def pack(directory: Path) -> bytes:
    """A record directory as gzipped tar bytes (paths relative to it)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        tar.add(directory, arcname=".")
    return buf.getvalue()


def unpack(blob: bytes, directory: Path):
    directory.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(blob), mode="r:gz") as tar:
        tar.extractall(directory, filter="data")


def core_share() -> int:
    """This task's share of the host's cores: the cores over the worker threads the
    scheduler knows on this host (so a host is never oversubscribed), at least 1;
    JETBENCH_THREADS_PER_RUN overrides it."""
    if os.environ.get("JETBENCH_THREADS_PER_RUN"):
        return max(1, int(os.environ["JETBENCH_THREADS_PER_RUN"]))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        from distributed import get_worker

        worker = get_worker()
        host = worker.address.rsplit(":", 1)[0]
        info = worker.client.scheduler_info()["workers"] if worker.client else {}
        threads = sum(w["nthreads"] for addr, w in info.items() if addr.rsplit(":", 1)[0] == host) or worker.state.nthreads
    except (ImportError, ValueError, AttributeError, KeyError, OSError):
        threads = 1
    return max(1, cores // max(1, threads))


def host_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def host_load(host: str, dask_scheduler=None) -> tuple[int, int]:
    """On the scheduler: (runs waiting anywhere, runs executing on `host`). A worker holds up
    to its threads' worth executing and may hold more queued behind them, which wait too."""
    waiting = sum(1 for ts in dask_scheduler.tasks.values() if ts.state in ("queued", "no-worker", "waiting"))
    executing = 0
    for ws in dask_scheduler.workers.values():
        busy = len(ws.processing)
        waiting += max(0, busy - ws.nthreads)
        if ws.host == host:
            executing += min(busy, ws.nthreads)
    return waiting, executing


def threads_to_grant(share: int, cores: int, waiting: int, executing: int) -> int:
    """A run's threads (design §3, "Scheduling"): its share while other runs wait for a core;
    when none waits, an equal part of the host's cores among the runs executing on it."""
    if waiting > 0:
        return share
    return max(share, min(cores, cores // max(1, executing)))


def _load_now():
    """(waiting, executing on this host) from the scheduler, or None where it cannot be asked."""
    try:
        from distributed import get_worker

        worker = get_worker()
        host = worker.address.rsplit(":", 1)[0].rsplit("/", 1)[-1]
        return worker.client.run_on_scheduler(host_load, host)
    except Exception:      # outside a worker, or a scheduler that cannot import this module
        return None


def _die_with_parent():
    """In the solver process (Linux): be killed when the worker that started it dies, so a
    killed worker leaves no orphan run behind on the host."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _stop_requested(event) -> bool:
    try:
        return event is not None and event.is_set()
    except Exception:      # the scheduler is gone: the client is gone too, nobody to tell
        return False


def run_solver(solver: str, case_name: str, case_text: str, set_args: list, resume_blob: bytes | None = None,
               threads: int | None = None, stop_event: str | None = None) -> dict:
    """Run `python -m <solver> run CASE --out REC ...` in a scratch directory; return its exit
    code, the end of its stderr, wall and CPU seconds, peak resident memory (MB), the host,
    the fingerprint of the code that ran (source_fingerprint) and the record as bytes (None
    if the solver wrote none, e.g. a case error).

    `stop_event` names a Dask Event the client sets to stop the study: a task that sees it
    before its run starts returns at once (`not_started`), and a run in flight gets SIGTERM,
    which it serves as an interrupt (a checkpoint in its record), as it does at the terminal."""
    event = None
    if stop_event:
        from distributed import Event

        event = Event(stop_event)
        if _stop_requested(event):
            return {"not_started": True, "record": None, "source": source_fingerprint(solver)}
    # A fixed thread count (the argument, or JETBENCH_THREADS_PER_RUN) is kept; otherwise the
    # run starts on its share and is granted idle cores when nothing waits (impact/threads.py).
    fixed = bool(threads) or bool(os.environ.get("JETBENCH_THREADS_PER_RUN"))
    threads = threads or core_share()
    cores = host_cores()
    granted = threads
    with tempfile.TemporaryDirectory(prefix="jetbench-task-") as tmp:
        tmp = Path(tmp)
        case = tmp / f"{case_name}.toml"
        case.write_text(case_text, encoding="utf-8")
        record = tmp / "record"
        cmd = [sys.executable, "-m", SOLVERS[solver].package, "run", str(case), "--out", str(record), "--quiet", *set_args]
        if resume_blob is not None:
            unpack(resume_blob, record)
            cmd.append("--resume")
        env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS="1")
        grant_file = tmp / "threads"
        if not fixed and cores > threads:
            grant_file.write_text(f"{threads}\n")
            env.update(NUMBA_NUM_THREADS=str(cores), **{GRANT_ENV: str(grant_file)})
        start = time.perf_counter()
        with open(tmp / "stderr", "wb") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env, cwd=tmp,
                                    preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
            told = False
            polls = 0
            granted_most = threads
            while True:
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG if event is not None or GRANT_ENV in env else 0)
                if pid:
                    break
                # The exit is seen within 0.05 s; the stop event (a scheduler round trip) every 0.5 s.
                if not told and polls % 10 == 0 and _stop_requested(event):
                    # os.kill, not proc.send_signal: that polls first, and a poll that reaps a
                    # child which has just exited leaves wait4 above without its status (ECHILD).
                    # Until wait4 reaps it the pid stays this child's, a zombie at worst.
                    os.kill(proc.pid, signal.SIGTERM)
                    told = True
                # Every 2 s: idle cores for this run when nothing waits (the scheduler asked).
                if GRANT_ENV in env and not told and polls % 40 == 20 \
                        and Path(str(grant_file) + LISTENING_SUFFIX).exists():
                    load = _load_now()
                    want = threads if load is None else threads_to_grant(threads, cores, *load)
                    if want != granted:
                        grant_file.with_suffix(".new").write_text(f"{want}\n")
                        os.replace(grant_file.with_suffix(".new"), grant_file)
                        os.kill(proc.pid, signal.SIGUSR1)
                        granted_most = max(granted_most, want)
                        granted = want
                polls += 1
                time.sleep(0.05)
            proc.returncode = os.waitstatus_to_exitcode(status)    # reaped here: Popen must not wait again
        wall = time.perf_counter() - start
        stderr = (tmp / "stderr").read_bytes().decode(errors="replace")[-2000:]
        blob = pack(record) if (record / "summary.json").exists() else None
    return {"returncode": os.waitstatus_to_exitcode(status), "stderr": stderr, "wall_s": wall,
            "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": usage.ru_maxrss / 1024.0,
            "host": socket.gethostname(), "threads": threads, "threads_most": granted_most,
            "source": source_fingerprint(solver), "record": blob}

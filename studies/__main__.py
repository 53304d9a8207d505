"""`python -m studies run STUDY --out DIR [--scheduler ADDRESS] [--workers N]` (design §8), also
`jetbench study STUDY ...`; STUDY is a study file or a bundled study's name (paper).

Without --scheduler a LocalCluster of worker processes, one per core (or --workers), runs
the study on this machine; with it, an existing Dask scheduler does (`dask scheduler`,
`dask worker`, or dask-jobqueue on a batch system). Writes DIR/runs/<solver>/<run>/ (the
records), DIR/study.csv, DIR/study.json, DIR/tasks.json, DIR/study.md and its figures.

Exit status: 0 when every run came back (whatever its status), 1 when a run was lost,
2 for a bad study file, an --out that no study wrote, an --out another study is writing, an
unreachable scheduler or a file-system failure (one line on stderr), 128 + the signal's
number when SIGINT (Ctrl-C) or SIGTERM stopped it: the runs in flight keep their
checkpoints, and the same command again resumes them.
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path


# More local worker processes than this is a typo, not a machine.
MAX_WORKERS = 1024


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("study", help="study file (TOML), or the name of a bundled study (e.g. paper)")
    p.add_argument("--out", required=True, help="study directory (records, study.csv, figures)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tls://10.0.0.5:8786")
    p.add_argument("--tls-ca-file", metavar="PEM", help="TLS: the certificate authority the scheduler's "
                   "certificate is checked against")
    p.add_argument("--tls-cert", metavar="PEM", help="TLS: this client's certificate")
    p.add_argument("--tls-key", metavar="PEM", help="TLS: this client's private key")
    p.add_argument("--security", metavar="YAML", help="a Dask configuration file holding distributed.comm.tls.* "
                   "(the settings of distributed.Security)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="how long to wait for --scheduler to answer (default 10)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


DESCRIPTION = "run a study and write its table, figures and section"


def main(argv=None, prog="python -m studies") -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    add_arguments(sub.add_parser("run", help=DESCRIPTION, description=DESCRIPTION))
    return execute(parser.parse_args(argv))


def execute(args) -> int:
    from .spec import StudyError, load_study, resolve_study

    if not 0 < args.connect_timeout <= 3600:
        print(f"error: --connect-timeout has value {args.connect_timeout:g}; allowed: seconds in (0, 3600]",
              file=sys.stderr)
        return 2
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        print(f"error: --workers has value {args.workers}; allowed: an integer in [1, {MAX_WORKERS}]", file=sys.stderr)
        return 2
    try:
        study = load_study(resolve_study(args.study))
    except StudyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        import distributed  # noqa: F401  (the scheduler of every study, local or a cluster)
    except ImportError:
        print("error: a study runs on Dask, which this installation lacks; allowed: pip install 'jetbench[study]' "
              "(dask[distributed] and bokeh; make venv installs it)", file=sys.stderr)
        return 2
    from . import table
    from .execute import execute, security_of

    out = Path(args.out)
    start = time.perf_counter()
    try:
        security = security_of(args.tls_ca_file, args.tls_cert, args.tls_key, args.security)
        result = execute(study, out, scheduler=args.scheduler, workers=args.workers, quiet=args.quiet,
                         security=security, connect_timeout=args.connect_timeout)
        if result["signal"]:
            stopped = [k for k, t in result["tasks"].items() if t.get("outcome") == "recorded"
                       and t.get("status") == "interrupted"]
            print(f"study {study.name}: stopped by {result['signal']}; {len(stopped)} run(s) interrupted with "
                  f"their checkpoints in {out / 'runs'}; the table was not rewritten; the same command again "
                  "resumes them", file=sys.stderr)
            return 128 + int(getattr(signal, result["signal"]))
        table.write(study, out, result["tasks"])
    except StudyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"error: cannot write the study at {out}: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    from comparisons.vv.checks import load_tolerances
    from comparisons.report.study_section import section

    lines, figs = section(out, load_tolerances()["convergence"], out / "figures")
    lines += [f"![{caption}](figures/{path.name})" for path, caption in figs]
    from comparisons.report.markdown import table_safe
    (out / "study.md").write_text("\n".join(table_safe(lines)) + "\n")
    lost = [k for k, t in result["tasks"].items() if t.get("outcome") == "lost"]
    retried = [k for k, t in result["tasks"].items() if t.get("worker_deaths", 0) > 0 and t.get("outcome") != "lost"]
    print(f"study {study.name}: {result['ran']} ran, {result['reused']} reused, {len(lost)} lost, "
          f"{len(retried)} retried after a worker died, {time.perf_counter() - start:.1f} s; "
          f"wrote {out / 'study.csv'} and {out / 'study.md'}")
    for k in retried:
        print(f"  retried: {k} ({result['tasks'][k]['worker_deaths']} worker(s) died under it)", file=sys.stderr)
    for k in lost:
        print(f"  lost: {k}: {result['tasks'][k]['error']}", file=sys.stderr)
    return 1 if lost else 0


def _main(argv=None, run=None) -> int:
    """main (or `run()`), with a Ctrl-C outside the runs (planning, writing the table) as one line."""
    try:
        return main(argv) if run is None else run()
    except KeyboardInterrupt:
        print("study: interrupted before or after its runs; nothing of them was lost", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(_main())

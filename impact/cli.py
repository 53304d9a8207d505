"""The `run` command both solvers share (SPEC §8):
`python -m SOLVER run CASE.toml --out DIR [--t-end US] [--<factor> K] [--set KEY=VALUE ...]`.

Exit status: 0 when the run ends normally, 1 when it fails (a blow-up), 2 for a bad case,
an `--out` that is not ours to write (a user's directory, a record without `--overwrite`), an
unusable record to resume, or an environment failure (an unwritable `--out`, a full disk):
one line on stderr, and the record there, if any, as it was. 128 + the signal's number when a
signal interrupted it (130 for Ctrl-C, 143 for SIGTERM; the record has a checkpoint).
"""
from __future__ import annotations

import argparse
import signal
import sys

from .case import CaseError, load_case, parse_override
from .records import RecordError, environment_error


def run_command(argv, *, prog, solver, description, factor, factor_key, factor_help, load_runner,
                figure_of_merit, ok_statuses=("complete",)) -> int:
    """Parse the command line, validate the case, call the solver, print its figure of merit.

    `solver` is the case section ("sph" or "fem"); `factor` the name of the resolution option
    and `factor_key` the case key it sets; `load_runner()` imports and returns the solver's
    run(case, out_dir, quiet) only after the case is valid, so a bad case fails fast.
    """
    parser = argparse.ArgumentParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", required=True)
    run_p = sub.add_parser("run", help="run a case and write its run record")
    run_p.add_argument("case", help="case file (TOML)")
    run_p.add_argument("--out", required=True, help="run record directory")
    run_p.add_argument("--t-end", type=str, help=f"end time (µs, or with units) instead of {solver}.t_end")
    run_p.add_argument(f"--{factor}", type=int, help=factor_help)
    run_p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help=f"override a dotted case key, e.g. {solver}.courant=0.2")
    run_p.add_argument("--quiet", action="store_true", help="no progress bar")
    again = run_p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the interrupted run in --out from its checkpoint (same case and options), "
                            "or extend a complete one to a later --t-end")
    again.add_argument("--overwrite", action="store_true",
                       help="replace the record in --out (without it, a record there is an error)")
    run_p.add_argument("--checkpoint-every", type=int, default=0, metavar="STEPS",
                       help="publish a resumable record every STEPS steps (default: only when interrupted)")
    args = parser.parse_args(argv)
    try:
        overrides = dict(parse_override(s) for s in args.set)
        if args.t_end is not None:
            overrides[f"{solver}.t_end"] = parse_override(f"v={args.t_end}")[1]
        if getattr(args, factor) is not None:
            overrides[factor_key] = getattr(args, factor)
        if args.checkpoint_every < 0:
            raise CaseError(f"--checkpoint-every has value {args.checkpoint_every}; allowed: a number of steps >= 0")
        case = load_case(args.case, overrides)
        summary = load_runner()(case, args.out, quiet=args.quiet, resume=args.resume,
                                checkpoint_every=args.checkpoint_every, overwrite=args.overwrite)
    except (CaseError, RecordError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:     # the file system: permissions, a file where a directory goes, a full disk
        print(f"error: {environment_error(exc, args.out)}", file=sys.stderr)
        return 2
    print(figure_of_merit(case, summary))
    if summary["status"] != "complete":
        print(f"  {summary['message']}", file=sys.stderr)
    if summary["status"] == "interrupted" and summary.get("signal"):
        return 128 + int(signal.Signals[summary["signal"]])
    return 0 if summary["status"] in ok_statuses else 1

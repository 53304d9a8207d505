"""The `run` command both solvers share (design §8):
`python -m SOLVER run CASE.toml --out DIR [--t-end US] [--<factor> K] [--set KEY=VALUE ...]`,
also reached as `jetbench run SOLVER CASE ...`.

Exit status: 0 when the run ends normally, 1 when it fails (a blow-up), 2 for a bad case,
an `--out` that is not ours to write (a user's directory, a record without `--overwrite`), an
unusable record to resume, or an environment failure (an unwritable `--out`, a full disk):
one line on stderr, and the record there, if any, as it was. 128 + the signal's number when a
signal interrupted it (130 for Ctrl-C, 143 for SIGTERM; the record has a checkpoint).
"""
from __future__ import annotations

import argparse
import dataclasses
import shlex
import signal
import sys
from typing import Callable

from .case import CaseError, load_case, parse_override, resolve_case
from .contract import RecordError
from .reading import read_summary, run_end
from .records import environment_error


@dataclasses.dataclass(frozen=True)
class RunCommand:
    """One solver's `run` command. `solver` is the case section ("sph" or "fem"); `factor`
    the name of the resolution option and `factor_key` the case key it sets; `load_runner()`
    imports and returns the solver's run(case, out_dir, ...) only after the case is valid, so
    a bad case fails fast; `figure_of_merit(case, summary)` is the run's last line."""
    solver: str
    description: str
    factor: str
    factor_key: str
    factor_help: str
    load_runner: Callable
    figure_of_merit: Callable
    ok_statuses: tuple = ("complete",)

    def add_arguments(self, p: argparse.ArgumentParser):
        p.add_argument("case", help="case file (TOML), or the name of a bundled case (jetbench cases)")
        p.add_argument("--out", required=True, help="run record directory")
        p.add_argument("--t-end", type=str, help=f"end time (µs, or with units) instead of {self.solver}.t_end")
        p.add_argument(f"--{self.factor}", type=int, help=self.factor_help)
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help=f"override a dotted case key, e.g. {self.solver}.courant=0.2 (jetbench keys lists them)")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        again = p.add_mutually_exclusive_group()
        again.add_argument("--resume", action="store_true",
                           help="continue the interrupted run in --out from its checkpoint (same case and options), "
                                "or extend a complete one to a later --t-end")
        again.add_argument("--overwrite", action="store_true",
                           help="replace the record in --out (without it, a record there is an error)")
        p.add_argument("--checkpoint-every", type=int, default=0, metavar="STEPS",
                       help="publish a resumable record every STEPS steps (default: only when interrupted)")

    def execute(self, args, command: str) -> int:
        """Run the parsed `args`; `command` is the command as the user typed it
        (`python -m sph run` or `jetbench run sph`), quoted in the resume hint."""
        try:
            overrides = dict(parse_override(s) for s in args.set)
            if args.t_end is not None:
                overrides[f"{self.solver}.t_end"] = parse_override(f"v={args.t_end}")[1]
            if getattr(args, self.factor) is not None:
                overrides[self.factor_key] = getattr(args, self.factor)
            if args.resume and args.t_end is None:
                overrides = {**record_end(args.out, self.solver), **overrides}
            if args.checkpoint_every < 0:
                raise CaseError(f"--checkpoint-every has value {args.checkpoint_every}; allowed: a number of "
                                "steps >= 0")
            case = load_case(resolve_case(args.case), overrides)
            summary = self.load_runner()(case, args.out, quiet=args.quiet, resume=args.resume,
                                         checkpoint_every=args.checkpoint_every, overwrite=args.overwrite)
        except (CaseError, RecordError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:     # the file system: permissions, a file where a directory goes, a full disk
            print(f"error: {environment_error(exc, args.out)}", file=sys.stderr)
            return 2
        print(self.figure_of_merit(case, summary))
        if summary["status"] != "complete":
            print(f"  {summary['message']}", file=sys.stderr)
        if summary["status"] == "interrupted":
            print(f"  continue with: {self.continue_command(args, command)}", file=sys.stderr)
            if summary.get("signal"):
                return 128 + int(signal.Signals[summary["signal"]])
        return 0 if summary["status"] in self.ok_statuses else 1


    def continue_command(self, args, command: str) -> str:
        """The command that continues the record `args` wrote: the same case and options, with
        --resume (which continues to the record's own end and snapshot times, `record_end`)."""
        words = [args.case, "--out", args.out]
        if args.t_end is not None:
            words += ["--t-end", args.t_end]
        if getattr(args, self.factor) is not None:
            words += [f"--{self.factor}", str(getattr(args, self.factor))]
        for text in args.set:
            words += ["--set", text]
        if args.quiet:
            words.append("--quiet")
        if args.checkpoint_every:
            words += ["--checkpoint-every", str(args.checkpoint_every)]
        return " ".join([command, *map(shlex.quote, words), "--resume"])


def compiling_note(summary: dict) -> str:
    """The words " (of which 35.8 s compiling)" for a figure of merit, where the run compiled kernels
    (impact/compiling.py); empty on a warm cache."""
    seconds = summary.get("compile_s") or 0.0
    return f" (of which {seconds:.1f} s compiling)" if seconds >= 0.05 else ""


def record_end(out, solver: str) -> dict:
    """The end time and snapshot times of the record at `out`, as case overrides: what
    `--resume` without --t-end continues to (design §10). Empty where `out` holds no readable
    record; the writer then says why it cannot be resumed."""
    try:
        summary = read_summary(out)
    except (RecordError, OSError):
        return {}
    end = run_end(summary, solver)
    return {} if end is None else {f"{solver}.t_end": end[0], f"{solver}.snapshots": end[1]}


def run_command(argv, command: RunCommand, prog: str) -> int:
    """`python -m SOLVER run ...`: the module form of the command."""
    parser = argparse.ArgumentParser(prog=prog, description=command.description)
    sub = parser.add_subparsers(dest="command", required=True)
    command.add_arguments(sub.add_parser("run", help="run a case and write its run record",
                                         description=command.description))
    args = parser.parse_args(argv)
    return command.execute(args, f"{prog} run")

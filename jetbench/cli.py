"""The `jetbench` command: one argparse program over the packages' own commands, with the
bundled case and study files, so an installed copy runs from any directory.

    jetbench run sph|fem CASE --out DIR [options]     (python -m sph|reference_fem run)
    jetbench report|check --case CASE --sph DIR ...   (python -m comparisons report|check)
    jetbench study STUDY --out DIR [options]          (python -m studies run)
    jetbench convergence --level SPACING:VALUE ...    (python -m comparisons.vv.convergence)
    jetbench analyse NAME ...                         (an analysis: comparisons.ANALYSES)
    jetbench tangling RUN [RUN ...] [--json [FILE]]   (python -m comparisons.tangling)
    jetbench cases | studies | keys [sph|fem]
    jetbench compile [--jobs N]                      (fill the Numba cache: jetbench/compile.py)

CASE is a case file or a bundled case's name, STUDY a study file or a bundled study's name.
"""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys


def _version() -> str:
    from impact.provenance import code_version, library_versions

    libs = ", ".join(f"{k} {v}" for k, v in library_versions().items())
    return f"jetbench {code_version()} ({libs})"


class _VersionAction(argparse.Action):
    """--version on one unwrapped line of stdout, exit 0."""

    def __init__(self, option_strings, dest, help=None):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(_version())
        parser.exit(0)


def _print_rows(rows, header):
    """A plain aligned table on stdout (the last column runs on)."""
    rows = [header, *rows]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header) - 1)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1])


def build_parser() -> argparse.ArgumentParser:
    from comparisons.__main__ import COMMANDS as COMPARE_COMMANDS, add_arguments as compare_arguments
    from impact.solvers import SOLVERS
    from studies.__main__ import DESCRIPTION as STUDY_DESCRIPTION, add_arguments as study_arguments

    parser = argparse.ArgumentParser(prog="jetbench", description="SPH and axisymmetric FEM of a liquid cylinder hitting a rigid wall, compared as records with declared tolerances.",
                                     epilog="jetbench COMMAND --help gives each command's options.")
    parser.add_argument("--version", action=_VersionAction, help="print the version and the numerical libraries' versions, then exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = sub.add_parser("run", help="run a solver on a case and write its run record",
                         description="run a solver on a case and write its run record")
    solvers = run.add_subparsers(dest="solver", required=True, metavar="SOLVER")
    for name, solver in SOLVERS.items():      # each solver's own `run` command (impact/cli.py: RunCommand)
        command = importlib.import_module(f"{solver.package}.__main__").COMMAND
        p = solvers.add_parser(name, help=command.description, description=command.description)
        command.add_arguments(p)
        p.set_defaults(run_command=command)
    for name, text in COMPARE_COMMANDS.items():
        p = sub.add_parser(name, help=text, description=text)
        compare_arguments(p)
        p.set_defaults(own_parser=p)           # its usage errors name `jetbench report|check`
    study_arguments(sub.add_parser("study", help=STUDY_DESCRIPTION, description=STUDY_DESCRIPTION))
    sub.add_parser("convergence", add_help=False, prefix_chars="\0",
                   help="classify convergence levels given as numbers or records (--help for its options)"
                   ).add_argument("rest", nargs=argparse.REMAINDER)
    from comparisons import ANALYSES

    text = "one of the analyses of particular questions: " + "; ".join(f"{k}: {v[1]}" for k, v in ANALYSES.items())
    analyse = sub.add_parser("analyse", help="run an analysis of the records (jetbench analyse NAME --help)",
                             description=text)
    analyse.add_argument("name", choices=tuple(ANALYSES), help="the analysis")
    analyse.add_argument("rest", nargs=argparse.REMAINDER, help="its own options")
    sub.add_parser("tangling", add_help=False, prefix_chars="\0",
                   help="the disorder of any records' radial-velocity lines per window (jetbench tangling --help)"
                   ).add_argument("rest", nargs=argparse.REMAINDER)
    sub.add_parser("cases", help="list the bundled case files", description="list the bundled case files")
    sub.add_parser("studies", help="list the bundled study files", description="list the bundled study files")
    keys = sub.add_parser("keys", help="list the case keys with their defaults, units and meanings",
                          description="list every case key (one solver's section when given) with its default, "
                                      "internal unit and meaning, from the one parameter table (impact/case.py)")
    keys.add_argument("section", nargs="?", choices=tuple(SOLVERS), help="only this solver's keys")
    text = "compile every solver's Numba kernels into the cache on short runs (make venv runs it)"
    compile_ = sub.add_parser("compile", help=text, description=text)
    compile_.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    return parser


def main(argv=None) -> int:
    """The command; output cut short by its reader (`jetbench keys | head`) ends it quietly,
    with 128 + SIGPIPE as a shell's own commands do."""
    try:
        return _main(argv)
    except BrokenPipeError:
        # Python flushes stdout again at exit: point it at nothing so that says nothing.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE


def _main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.command == "run":
        return args.run_command.execute(args, f"jetbench run {args.solver}")
    if args.command in ("report", "check"):
        from comparisons.__main__ import execute
        return execute(args, args.own_parser)
    if args.command == "study":
        from studies.__main__ import _main, execute
        return _main(run=lambda: execute(args))
    if args.command == "convergence":
        from comparisons.vv.convergence import main as convergence_main
        return convergence_main(args.rest, prog="jetbench convergence")
    if args.command == "tangling":
        from comparisons.tangling import main as tangling_main
        return tangling_main(args.rest, prog="jetbench tangling")
    if args.command == "analyse":
        from comparisons import ANALYSES

        module = importlib.import_module(ANALYSES[args.name][0])
        return module.main(args.rest, prog=f"jetbench analyse {args.name}")
    if args.command == "compile":
        if args.jobs < 1:
            print(f"error: --jobs has value {args.jobs}; allowed: an integer of at least 1", file=sys.stderr)
            return 2
        from .compile import compile_kernels
        return compile_kernels(args.jobs)
    if args.command == "cases":
        from impact.case import bundled_cases
        _print_rows([(name, str(path)) for name, path in bundled_cases().items()], ("case", "file"))
        return 0
    if args.command == "studies":
        from studies.spec import bundled_studies
        _print_rows([(name, str(path)) for name, path in bundled_studies().items()], ("study", "file"))
        return 0
    from impact.case import parameter_rows
    _print_rows(parameter_rows(args.section), ("key", "default", "unit", "meaning"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`python -m comparisons report|check --case CASE.toml --sph DIR [--sph DIR ...] --fem DIR [--fem DIR ...] --out DIR`

`report` writes reports/<case>/ (report.md, index.html, figures); `check` prints every
declared check with value, limit and PASS/FAIL and exits 1 when a gate fails. Both read
run records only (design §6, §8). Several SPH resolutions and several FEM meshes make the
convergence study; the finest of each method is compared with the other. `--ale` adds ALE
records (fem.mode = "ale"), the mesh reference after the Lagrangian phase.

`--study DIR` (a study's directory, `python -m studies run`): the convergence levels, the
runs the checks judge and the sensitivity rows are then the study's records, read through
its study.csv (comparisons/report/study_section.py: records), and `--sph`/`--fem` give the long
runs behind the figures of the whole flow (Figs. 2, 3, 6, 7, the phases and the ALE
section). Without it, the `--sph`/`--fem` runs are the levels too. `--other-study DIR` (with
`--study`): a study of the same case with the other SPH geometry, whose SPH levels join the
three-method section (comparisons/report/methods_section.py). `--beside DIR`: a long SPH run of
the other geometry, listed only in the whole-flow table at 85 µs. Records of different
physical models are refused (exit 2).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from impact.case import CaseError, load_case, resolve_case
from impact.contract import RecordError

from .vv.checks import evaluate, format_table
from .vv.models import one_physical_model
from .vv.runs import load_run


def add_arguments(p: argparse.ArgumentParser):
    """The options of `report` and `check` (the same for both)."""
    p.add_argument("--case", required=True, help="case file (TOML), or the name of a bundled case")
    p.add_argument("--sph", action="append", default=[], metavar="DIR",
                   help="SPH run record (repeat for several resolutions)")
    p.add_argument("--fem", action="append", default=[], metavar="DIR",
                   help="FEM run record (repeat for several meshes)")
    p.add_argument("--ale", action="append", default=[], metavar="DIR",
                   help="FEM run record in ALE mode (repeat for several meshes): the mesh reference after "
                        "the Lagrangian phase")
    p.add_argument("--ale-ensemble", action="append", default=[], metavar="DIR",
                   help="an ALE ensemble study (make ale-ensemble): the mesh reference's horizon t_ref "
                        "(comparisons/analyses/horizon.py), after which ALE numbers are samples")
    p.add_argument("--tangling", metavar="FILE",
                   help="the tangling study's result.json (make tangling-study): the open question's verdict")
    p.add_argument("--out", help="output directory (report: required)")
    p.add_argument("--study", metavar="DIR",
                   help="a study's directory (jetbench study): its records are the convergence levels, "
                        "the checked runs and the sensitivity rows; the report adds its mesh-versus-particle "
                        "section")
    p.add_argument("--other-study", action="append", default=[], metavar="DIR",
                   help="with --study: a study of the same case with the other SPH geometry (3D or r–z), "
                        "whose SPH levels join the three-method section")
    p.add_argument("--beside", action="append", default=[], metavar="DIR",
                   help="a long SPH run of the other geometry, listed beside the long runs in the whole-flow "
                        "table at 85 µs")
    p.add_argument("--reference", action="append", default=[], metavar="DIR",
                   help="a mesh-reference study (studies/reference.toml; repeat for reference_fine.toml): its "
                        "Lagrangian levels are the FEM levels of every table and gate, its ALE levels judge the "
                        "curve window after the Lagrangian run's end")
    p.add_argument("--controls", action="append", default=[], metavar="DIR",
                   help="a study of negative controls (studies/controls_rz.toml), declared in its [controls]")
    p.add_argument("--late-flow", action="append", default=[], metavar="DIR",
                   help="an SPH level to 90 µs for the late flow's table over windows (make late-flow's levels; "
                        "comparisons/analyses/late_flow.py), judged against the --ale records")
    p.add_argument("--late-study", metavar="DIR",
                   help="a study of the same SPH family to a later end (studies/late_3d.toml), for the curve "
                        "windows past the study's end")


COMMANDS = {"report": "write the report and its figures", "check": "evaluate the declared checks"}


def main(argv=None, prog="python -m comparisons") -> int:
    parser = argparse.ArgumentParser(prog=prog, description="Compare run records.")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=text, description=text))
    sub.choices["check"].add_argument(
        "--strict", action="store_true",
        help="exit 1 also when a gate is INCONCLUSIVE, NOT EVALUATED or NOT RUN (without it only a FAIL, or a "
             "negative control not caught, exits 1); make check uses it")
    args = parser.parse_args(argv)
    return execute(args, parser)


def study_controls(study_dir) -> dict:
    """{control: its declaration} of a study's [controls] (study.json; studies/spec.py)."""
    meta = json.loads((Path(study_dir) / "study.json").read_text())
    return dict(meta.get("controls") or {})


def ale_horizon(ensemble_dirs, ale_runs):
    """(t_ref, reason, [(element size, member histories)]) of the ALE ensemble studies with
    the --ale records as each mesh's member 0 (open_question.ale_meshes); None without an
    ensemble."""
    if not ensemble_dirs:
        return None
    from .analyses.horizon import reference_horizon
    from .analyses.open_question import ale_meshes

    return reference_horizon(list(ale_meshes(ensemble_dirs, ale_runs).items()))


def execute(args, parser) -> int:
    """Run `report` or `check` (args.command) on the parsed arguments; `parser.error` reports
    a usage error (exit 2)."""
    if not args.sph:
        parser.error("at least one --sph record is needed")
    try:
        case_path = resolve_case(args.case)
        case = load_case(case_path)
        runs = [load_run(d, "sph") for d in args.sph] + [load_run(d, "fem") for d in args.fem]
        ale_runs = [load_run(d, "fem") for d in args.ale]
    except (CaseError, RecordError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from .report.study_section import records

    levels, rows = None, None
    if args.study:
        if not (Path(args.study) / "study.csv").exists():
            print(f"error: --study {args.study}: no study.csv there (run the study first: jetbench study)",
                  file=sys.stderr)
            return 2
        try:
            levels, rows = records(args.study, case)
        except (RecordError, ValueError, OSError, KeyError) as exc:
            print(f"error: --study {args.study}: {exc}", file=sys.stderr)
            return 2
        if not levels:
            print(f"error: --study {args.study}: no finished run of the case's physical model in its factorial",
                  file=sys.stderr)
            return 2
    if args.other_study and not args.study:
        parser.error("--other-study needs --study (the report's own study gives the FEM levels)")
    for other in args.other_study:
        try:
            if not records(other, case)[0]:
                raise ValueError("no finished run of the case's physical model in its factorial")
        except (RecordError, ValueError, OSError, KeyError) as exc:
            print(f"error: --other-study {other}: {exc}", file=sys.stderr)
            return 2
    try:
        beside = [load_run(d, "sph") for d in args.beside]
        late_flow_levels = [load_run(d, "sph") for d in args.late_flow]
    except RecordError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for flag, group, mode in (("--fem", runs, "lagrangian"), ("--ale", ale_runs, "ale")):
        for run in group:
            if run.method == "fem" and run.summary.get("mode", "lagrangian") != mode:
                print(f"error: {run.path} is a FEM run in mode {run.summary.get('mode')!r}; {flag} takes {mode} "
                      "records", file=sys.stderr)
                return 2
    reference, controls, late, declared = None, [], [], {}
    try:
        if args.reference:
            from .vv.curves import reference_levels

            reference = reference_levels(args.reference, case)
            if not reference.lagrangian:
                raise ValueError(f"--reference {' '.join(args.reference)}: no Lagrangian level")
        for d in ([args.study] if args.study else []) + args.controls:
            declared.update(study_controls(d))
        for d in args.controls:
            controls += records(d, case)[1]
        if args.late_study:
            late = records(args.late_study, case)[0]
    except (RecordError, ValueError, OSError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if levels is not None and reference is not None:
        levels = [r for r in levels if r.method != "fem"] + list(reference.lagrangian)
    rows = (rows or []) + controls if (rows or controls) else rows
    for run in runs + ale_runs + beside + (levels or []) + late + late_flow_levels:
        if run.summary["case"] != case.name:
            print(f"error: {run.path} is a run of case {run.summary['case']!r}, not {case.name!r}", file=sys.stderr)
            return 2
    problem = one_physical_model(case, case_path, runs + ale_runs + beside + (levels or []) + late + late_flow_levels)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.command == "report":
        if not args.out:
            parser.error("report needs --out")
        from .report.report import build, claim_report_out, staged_report
        try:
            claim_report_out(Path(args.out))
            horizon = ale_horizon(args.ale_ensemble, ale_runs)
            tangling = json.loads(Path(args.tangling).read_text()) if args.tangling else None
        except (RecordError, ValueError, OSError, KeyError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        try:
            from .report.curve_report import cpu_of

            other_levels = [r for d in args.other_study for r in records(d, case)[0] if r.method == "sph"]
            with staged_report(Path(args.out)) as stage:
                md, results = build(case, runs, stage, ale_runs=ale_runs, study_dir=args.study, levels=levels,
                                    sensitivity_rows=rows, other_studies=args.other_study, beside=beside,
                                    horizon=horizon, tangling=tangling, reference=reference,
                                    reference_dirs=args.reference, late_levels=late, declared=declared,
                                    cpu=cpu_of([args.study, *args.reference, *args.other_study, args.late_study]),
                                    other_levels=other_levels, late_flow_levels=late_flow_levels)
            md = Path(args.out) / md.name
        except RecordError as exc:      # a record read only while the report is written (snapshots)
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:          # an unwritable --out, a file where it goes, a full disk
            where = f" ({exc.filename})" if exc.filename else ""
            print(f"error: cannot write the report at {args.out}: {exc.strerror or exc}{where}", file=sys.stderr)
            return 2
        from .report.curve_report import counts_line

        gates = [r for r in results if r.kind == "gate"]
        print(f"wrote {md} and index.html; gates: {counts_line(gates)}")
        return 0
    results = evaluate(case, levels if levels is not None else runs)
    print(format_table(results))
    # design §8: a FAIL fails the check; INCONCLUSIVE (the levels cannot decide), NOT EVALUATED
    # (the runs given do not allow the gate) and NOT RUN (a gate for a level not given) are
    # named, each under its own word, and fail it only with --strict.
    gates = [r for r in results if r.kind == "gate" and r.status != "PASS"]
    for r in gates:
        print(f"GATE {r.status}: {r.id} ({r.run}): {r.detail}", file=sys.stderr)
    failing = [r for r in gates if r.status == "FAIL" or getattr(args, "strict", False)]
    from .vv.checks import controls_caught, group_controls, negative_controls
    from .vv.runs import fem_levels

    controls, failed_controls = group_controls(rows)
    uncaught = []
    if controls:
        fem_all = [r for r in (levels if levels is not None else runs) if r.method == "fem"]
        try:
            caught = controls_caught(negative_controls(case, controls, fem_levels(fem_all), min_levels=2,
                                                       declared=declared), failed_controls, declared)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        must = [name for name, ok in caught.items() if ok is not None]
        uncaught = [name for name in must if not caught[name]]
        print(f"negative controls: {len(must) - len(uncaught)} of the {len(must)} that must FAIL do"
              + (f"; not caught: {', '.join(uncaught)}" if uncaught else "")
              + (f"; {len(caught) - len(must)} reported as they are" if len(caught) > len(must) else ""))
    from .report.curve_report import counts_line

    print(f"gates: {counts_line([r for r in results if r.kind == 'gate'])}; findings: "
          f"{counts_line([r for r in results if r.kind == 'finding'])} (findings never fail the build)")
    if gates and not failing:
        print(f"not failing the check without --strict: {', '.join(f'{r.id} ({r.status})' for r in gates)}",
              file=sys.stderr)
    return 1 if failing or uncaught else 0


if __name__ == "__main__":
    sys.exit(main())

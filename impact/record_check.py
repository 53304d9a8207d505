"""Whether a directory keeps the run-record contract of impact/contract.py (design §3):
`python -m impact.record_check DIR ...` prints what each record lacks and exits 1 if any does."""
from __future__ import annotations

from .contract import (COMMON_FIELDS, FINISHED_STATUSES, METHOD_FIELDS, RECORD_FORMAT, SUMMARY_FIELDS, RecordError,
                       required_summary_keys)
from .reading import check_snapshots, read_history, read_summary


def check_record(run_dir) -> list[str]:
    """What `run_dir` lacks of the contract (empty when it keeps it): the summary's keys for
    its method and status, a known status and method, and, for a finished run, a history with
    every required column, finite, in time order to t_reached (impact.records.read_history)
    and the snapshots its pvd lists."""
    try:
        summary = read_summary(run_dir)
    except RecordError as exc:
        return [str(exc)]
    problems = [f"{run_dir}: summary lacks {key!r} ({meaning})" for key, meaning in
                {**SUMMARY_FIELDS, **COMMON_FIELDS, **METHOD_FIELDS.get(summary.get("method"), {})}.items()
                if key in required_summary_keys(summary) and key not in summary]
    if summary["method"] not in METHOD_FIELDS:
        problems.append(f"{run_dir}: method {summary['method']!r} not one of {', '.join(METHOD_FIELDS)}")
    if summary["format"] != RECORD_FORMAT:
        problems.append(f"{run_dir}: format {summary['format']!r}, not {RECORD_FORMAT!r}")
    if summary["status"] in FINISHED_STATUSES:
        try:
            read_history(run_dir, summary)
            check_snapshots(run_dir)
        except RecordError as exc:
            problems.append(str(exc))
    return problems


def main(argv=None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m impact.record_check",
                                     description="check run records against the record contract")
    parser.add_argument("records", nargs="+", metavar="DIR")
    args = parser.parse_args(argv)
    bad = 0
    for d in args.records:
        problems = check_record(d)
        bad += bool(problems)
        for p in problems:
            print(p)
    print(f"{len(args.records) - bad} of {len(args.records)} records keep the contract")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())

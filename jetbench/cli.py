"""`jetbench run sph|fem CASE ...`, `jetbench report|check ...`, `jetbench study STUDY ...`,
`jetbench cases`: each passes its arguments to the module command it names
(`python -m sph|reference_fem run`, `python -m comparisons report|check`,
`python -m studies run`). CASE (and `--case`) may be a file or a bundled case's name."""
from __future__ import annotations

import sys
from pathlib import Path

USAGE = ("usage: jetbench run sph|fem CASE --out DIR [options]\n"
         "       jetbench report|check --case CASE --sph DIR ... [options]\n"
         "       jetbench study STUDY.toml --out DIR [--scheduler ADDRESS] [--workers N]\n"
         "       jetbench cases\n"
         "CASE is a case file or the name of a bundled case (jetbench cases lists them).")


def bundled_cases() -> dict:
    """{name: path} of the case files shipped with the package: jetbench/cases/ in an
    installed wheel, the checkout's cases/ in an editable install."""
    here = Path(__file__).resolve().parent
    for folder in (here / "cases", here.parent / "cases"):
        if folder.is_dir():
            return {p.stem: p for p in sorted(folder.glob("*.toml"))}
    return {}


def resolve_case(text: str) -> str:
    """A path that exists is itself; otherwise a bundled case's name (with or without .toml)."""
    if Path(text).exists():
        return text
    cases = bundled_cases()
    name = text[:-5] if text.endswith(".toml") else text
    return str(cases[name]) if name in cases else text   # the command then reports the missing file


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command == "cases":
        for name, path in sorted(bundled_cases().items()):
            print(f"{name}\t{path}")
        return 0
    if command == "run":
        if len(rest) < 2 or rest[0] not in ("sph", "fem"):
            print(USAGE, file=sys.stderr)
            return 2
        solver, case, rest = rest[0], resolve_case(rest[1]), rest[2:]
        if solver == "sph":
            from sph.__main__ import main as solver_main
        else:
            from reference_fem.__main__ import main as solver_main
        return solver_main(["run", case, *rest])
    if command in ("report", "check"):
        if "--case" in rest:
            i = rest.index("--case")
            if i + 1 < len(rest):
                rest[i + 1] = resolve_case(rest[i + 1])
        from comparisons.__main__ import main as comparisons_main
        return comparisons_main([command, *rest])
    if command == "study":
        from studies.__main__ import _main as study_main
        return study_main(["run", *rest])
    print(f"jetbench: unknown command {command!r}\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

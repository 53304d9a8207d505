"""The tangling study's verdict (design §6, "The open question decided"): reads the records of
`studies/tangling.toml` (and of the ALE ensembles, up to the horizon t_ref), forms each run
family's ensemble estimate and applies the rule declared in comparisons/analyses/tangling.py.

    python -m comparisons.analyses.open_question --study runs/study_tangling [--study runs/study_tangling_3d_res4] \\
        [--ale-study runs/study_ale_ensemble ...] --out reports/tangling

It writes OUT/tables.md (every family's estimate, the horizon, the verdict with its interval and
power) and OUT/result.json, which `make report` reads. A family with members still to run is
shown with the members it has; the rule says when that cannot decide.

`--prior OUT/result.json` lets a machine that holds only some of the studies' records decide
on all of them: each family, and the horizon, that no study given here supplies is taken from
the earlier result (its ensemble estimate as that run formed it), and its row names the result
it came from. A family that a study given here supplies is always formed again from its records.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

from impact.reading import read_history

from .horizon import reference_horizon
from ..report.markdown import write_page
from .tangling import WINDOW, Estimate, decide_open_question, ensemble_observables

# The families the rule reads, by their study rows (studies/tangling.toml): the default r–z
# lattice levels are the factorial runs, options are rows named rz_<option>_res<k>, the 3D
# families lattice3d_res<k> and paper3d_res1, and the printed scheme paper3d_printed_res1.
PRINTED_ROW = "paper3d_printed_res1"


def study_members(study: Path, partial: dict | None = None) -> tuple[dict, dict]:
    """{family: [history of each complete member]} and {family: members not complete}; the
    histories of members that ended early go to `partial` ({family: [history]}) when given."""
    families, missing = {}, {}
    with open(study / "study.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row["solver"] == "sph":
                name = row["row"] or _factorial_family(row)
            else:
                name = f"ale_{row['fem.element_size'].replace(' ', '')}"
            if row["status"] != "complete" or not row["record"]:
                missing.setdefault(name, []).append(f"member {row['member']}: {row['status']}"
                                                    + (f" at {float(row['t_reached_us']):.3g} µs" if row.get("t_reached_us") else ""))
                if partial is not None and row["record"] and (study / row["record"] / "history.csv").exists():
                    partial.setdefault(name, []).append(read_history(study / row["record"]))
                continue
            families.setdefault(name, []).append(read_history(study / row["record"]))
    return families, missing


def _factorial_family(row) -> str:
    """A factorial run's family name: the default r–z lattice (studies/tangling.toml) as
    rz_default_res<k>; a 3D one (studies/tangling_3d_res4.toml) by its layout."""
    k = row.get("sph.resolution") or "1"
    if row.get("sph.geometry") == "axisymmetric":
        return f"rz_default_res{k}"
    return f"{'lattice3d' if row.get('sph.layout') == 'lattice' else 'paper3d'}_res{k}"


def ale_meshes(ensemble_dirs, ale_records=()) -> dict:
    """{element size: [member histories]} of ALE ensemble studies, each mesh's member 0 the
    ALE record on it (the case itself), and a record's mesh without an ensemble one member
    (its mean in the mesh sequence, no spread). `ale_records`: loaded runs (comparisons/vv/runs.py)."""
    from ..vv.quantities import spacing_of

    meshes = {}
    for d in ensemble_dirs:
        families, _ = study_members(Path(d))
        for name, histories in families.items():
            meshes.setdefault(float(name[len("ale_"):-len("cm")]), []).extend(histories)
    for run in ale_records:
        meshes.setdefault(spacing_of(run.summary), []).append(run.history)
    return meshes


def _resolution(name: str) -> int:
    return int(name.rsplit("_res", 1)[1])


ENDED = " (ended early)"


def prior_rows(result: dict, source: str) -> list:
    """[(name, rate Estimate, disorder Estimate, source)] of the families a previous result
    (this program's result.json) holds, for the families whose records are not on this machine;
    `source` names the records it was formed from and the result that first carried it.
    A result written before it kept each family's window covered gives it as 1/U where U is
    the floor of one crossing over the window (Estimate.u); where the interval set U instead,
    the window cannot be known and the family is refused."""
    t_ref = result.get("t_ref")
    rows = []
    for name, f in result["families"].items():
        window = tuple(f["window"]) if "window" in f else (
            (WINDOW[0], min(WINDOW[1], t_ref)) if name.startswith("ALE ") and t_ref is not None else WINDOW)
        covered = f.get("covered")
        if covered is None:
            if not f["u"] > f["ci"]:
                raise ValueError(f"{source}: family {name!r} keeps no 'covered', and its U ({f['u']:.3g}) is its "
                                 f"interval, not the one-crossing floor 1/covered: rerun its study instead")
            covered = 1.0 / f["u"]
        rate = Estimate.from_summary(f["members"], f["rate"], f["ci"], f["u"], covered, window)
        disorder = Estimate.from_summary(f["members"], f["disorder"], f.get("disorder_ci", float("nan")),
                                         f.get("disorder_ci", float("nan")), covered, window)
        rows.append((name, rate, disorder, _carried(f.get("source"), source)))
    return rows


CARRIED = " (carried in "


def _carried(formed_from: str | None, prior: str) -> str:
    """A prior row's source: the records it was formed from and the first result that carried
    it here, so that running the same command again writes the same result."""
    formed_from = formed_from or "an earlier run"     # a result from before rows kept their source
    return formed_from if CARRIED in formed_from else f"{formed_from}{CARRIED}{prior})"


def result_of(verdict, interval, power, reasons, rows, t_ref=None, t_ref_reason="", missing=None) -> dict:
    """The result file's content (OUT/result.json, read by `make report` and by `prior_rows`):
    the verdict, and each table row's estimates with what a later run needs to read them again."""
    return {"verdict": verdict, "interval": interval, "power": power, "reasons": reasons, "t_ref": t_ref,
            "t_ref_reason": t_ref_reason,
            "families": {n: {"members": r.n, "rate": r.mean, "ci": r.ci, "u": r.u, "covered": r.covered,
                             "window": list(r.window), "disorder": d.mean, "disorder_ci": d.ci, "source": src}
                         for n, r, d, src in rows},
            "missing": missing or {}}


def _provenance(path: Path) -> str:
    """The path of a prior result, with the commit that last wrote it where git tracks it
    unchanged, so that a row taken from it names the result it came from."""
    git = ["git", "-C", str(path.parent)]
    try:
        changed = subprocess.run(git + ["status", "--porcelain", "--", path.name], capture_output=True, text=True,
                                 timeout=10).stdout.strip()
        commit = subprocess.run(git + ["log", "-1", "--format=%h", "--", path.name], capture_output=True,
                                text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return str(path)
    return f"{path} at {commit}" if commit and not changed else str(path)


def decide(families: dict, ale: dict, t_ref: float | None, partial: dict | None = None, prior=(), source=""):
    """(verdict, interval, power, reasons, table rows) from the families' histories; the
    printed scheme's family, when none of its members completed, from the part its members
    ran (`partial`), which the rule then cannot read if it covers too little of the window.
    `prior`: rows of `prior_rows`, each taken for a family none of the histories give (the ALE
    rows only when no ALE mesh is given). A table row is (name, rate, disorder, source)."""
    families = dict(families)
    if PRINTED_ROW not in families and partial and PRINTED_ROW in partial:
        families[PRINTED_ROW + ENDED] = partial[PRINTED_ROW]
    # Any other family none of whose members completed: shown with the part its members ran, as
    # an estimate the rule cannot use (it covers less than MIN_COVER of the window, or is no
    # level or option the rule reads), never as a level of the default family.
    ended = {f"{name}{ENDED}": hs for name, hs in (partial or {}).items()
             if name not in families and name != PRINTED_ROW and not name.startswith("rz_default_res")}
    rows = []
    for name, hs in sorted({**families, **ended}.items()):
        rows.append((name, *ensemble_observables(hs, WINDOW), source))
    if t_ref is not None:
        window = (WINDOW[0], min(WINDOW[1], t_ref))
        for label, hs in sorted(ale.items()):
            rate, disorder = ensemble_observables(hs, window) if window[1] > window[0] else (None, None)
            if rate is not None:
                rows.append((f"{label} (to t_ref = {t_ref:.3g} µs)", rate, disorder, source))
    have = {name.removesuffix(ENDED) for name, *_ in rows}
    any_mesh = any(name.startswith("ALE ") for name in have)

    def wanted(name):
        return not any_mesh if name.startswith("ALE ") else name.removesuffix(ENDED) not in have

    rows += [r for r in prior if wanted(r[0])]
    rows.sort(key=lambda r: (r[0].startswith("ALE "), r[0]))
    # The rule's inputs by the rows' names: a family that ended early is no estimate, except
    # the printed scheme's, which the rule reads to say it cannot be read.
    estimates = {name: rate for name, rate, *_ in rows if not name.startswith("ALE ")
                 and (not name.endswith(ENDED) or name.startswith(PRINTED_ROW))}
    levels = sorted(((_resolution(n), e) for n, e in estimates.items() if n.startswith("rz_default_res")))
    options = [(f"{n.rsplit('_res', 1)[0]}@{_resolution(n)}", e) for n, e in estimates.items()
               if n.startswith("rz_") and not n.startswith("rz_default_res")]
    others = [(n, e) for n, e in estimates.items() if n.startswith(("lattice3d_", "paper3d_"))
              and not n.startswith(PRINTED_ROW)]
    printed = next(((n, e) for n, e in estimates.items() if n.startswith(PRINTED_ROW)), None)
    meshes = [(name, rate) for name, rate, *_ in rows if name.startswith("ALE ")]
    verdict, interval, power, reasons = decide_open_question(levels, options, printed, meshes, others)
    return verdict, interval, power, reasons, rows


def main(argv=None, prog="python -m comparisons.analyses.open_question") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--study", action="append", default=[],
                    help="a tangling study's directory (repeat: studies/tangling.toml's and tangling_3d_res4.toml's)")
    ap.add_argument("--ale-study", action="append", default=[], help="an ALE ensemble study's directory")
    ap.add_argument("--ale", action="append", default=[],
                    help="an ALE record (each mesh's member 0; read only beside an --ale-study)")
    ap.add_argument("--prior", help="a previous result.json of this program: its families (and its t_ref) stand "
                                    "for those whose studies are not given here, each row naming where it came from")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    if not args.study and not args.prior:
        ap.error("give a tangling study (--study) or a previous result (--prior)")
    for flag, dirs in (("--study", args.study), ("--ale-study", args.ale_study)):
        for d in dirs:
            if not (Path(d) / "study.csv").exists():
                print(f"error: {flag} {d}: no study.csv there (run the study first: python -m studies run)",
                      file=sys.stderr)
                return 2
    partial = {}
    families, missing = {}, {}
    for d in args.study:
        more, short = study_members(Path(d), partial)
        for name, histories in more.items():
            families.setdefault(name, []).extend(histories)
        for name, why in short.items():
            missing.setdefault(name, []).extend(why)
    from ..vv.runs import load_run

    ale_missing = {}
    for d in args.ale_study:
        ale_missing.update(study_members(Path(d))[1])
    # The ALE records are the ensembles' member 0: without an ensemble they make no mesh row.
    meshes = ale_meshes(args.ale_study, [load_run(d, "fem") for d in args.ale]) if args.ale_study else {}
    ale = {f"ALE {size:g} cm ({len(hs)} members)": hs for size, hs in sorted(meshes.items())}
    prior, prior_result = [], {}
    if args.prior:
        prior_result = json.loads(Path(args.prior).read_text())
        prior_source = _provenance(Path(args.prior))
        prior = prior_rows(prior_result, prior_source)
    t_ref, why = None, "no ALE ensemble given"
    if args.ale_study:
        t_ref, why, _ = reference_horizon(list(meshes.items()))
    elif prior_result.get("t_ref") is not None:
        why = prior_result["t_ref_reason"]      # with the result that first carried it
        t_ref, why = prior_result["t_ref"], why if "; from " in why else f"{why}; from {prior_source}"
    here = ", ".join(args.study + args.ale_study + args.ale)
    verdict, interval, power, reasons, rows = decide(families, ale, t_ref, partial, prior, source=here)
    # The members that did not complete, of the families in the table: those of the studies
    # given here, and the prior's for its families taken.
    missing = {**missing, **ale_missing}
    taken = {name.removesuffix(ENDED) for name, *_, src in rows if src != here}
    missing.update({k: v for k, v in prior_result.get("missing", {}).items() if k in taken and k not in missing})
    lines = ["| family | members | crossings/µs beyond 3σ (mean ± 95 % interval) | its U (≥ 1 crossing/window) "
             "| disorder (1 − τ)/2 | window covered (µs) | records |",
             "|---|---|---|---|---|---|---|"]
    for name, rate, disorder, src in rows:
        # A prior result written before it kept the disorder's interval has none to show.
        spread = f" ± {disorder.ci:.2g}" if math.isfinite(disorder.ci) else ""
        lines.append(f"| {name} | {rate.n} | {rate.mean:.3g} ± {rate.ci:.2g} | {rate.u:.2g} | "
                     f"{disorder.mean:.3g}{spread} | {rate.covered:.3g} | {src} |")
    text = ["## The open question: tangling over 10–60 µs", "", *lines, "",
            f"Horizon of the mesh reference: t_ref = {t_ref if t_ref is None else f'{t_ref:.3g} µs'} ({why}).", "",
            f"**Verdict: {verdict}**" + (f" (finest level {interval[0]:.3g} ± {interval[1]:.2g} crossings/µs; "
                                         f"power: a rate of {power:.2g}/µs could not have been missed)" if interval else ""),
            "", *[f"- {r}" for r in reasons]]
    if missing:
        text += ["", "Members without a complete record: " + "; ".join(
            f"{k}: {', '.join(v)}" for k, v in sorted(missing.items()))]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tables.md").write_text("\n".join(text) + "\n")
    write_page(out, text, "The open question: does the tangling exist?")
    result = result_of(verdict, interval, power, reasons, rows, t_ref, why, missing)
    (out / "result.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())

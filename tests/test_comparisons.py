"""The comparison layer: metrics, phases, and the CI gates through the `check` command."""
import numpy as np
import pandas as pd
import pytest

from comparisons.__main__ import main as comparisons_main
from comparisons.vv.metrics import line_crossings, sprague_geers
from comparisons.analyses.phases import find_phases
from impact.case import load_case

from .conftest import PAPER, made_once


def test_sprague_geers_of_known_signals():
    t = np.linspace(0, 10, 2001)
    m = np.sin(t)
    assert sprague_geers(t, m, m) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    # Scaled by 1.2: magnitude error exactly 0.2, no phase error.
    M, P, C = sprague_geers(t, m, 1.2 * m)
    assert M == pytest.approx(0.2, rel=1e-12) and P == pytest.approx(0.0, abs=1e-7)
    # A quarter-period shift over whole periods is orthogonal: P = 1/2.
    t2 = np.linspace(0, 2 * np.pi * 5, 20001)
    M, P, C = sprague_geers(t2, np.sin(t2), np.cos(t2))
    assert P == pytest.approx(0.5, abs=1e-6) and abs(M) < 1e-6


def test_line_crossings_are_found_where_lines_cross():
    t = np.linspace(0, 4, 401)
    a, b = np.sin(np.pi * t), np.zeros_like(t)   # crosses zero at t = 1, 2, 3
    assert line_crossings(t, [a, b]) == pytest.approx([1.0, 2.0, 3.0], abs=1e-9)


def test_phases_of_synthetic_lines():
    import pandas as pd

    t = np.arange(0, 80, 0.01)
    ramp = np.minimum(t / 0.7, 1.0)        # steady from 0.7 µs
    cols = {"t": t}
    for k, p in enumerate(("p1", "p2", "p8", "p21", "p39", "p63")):
        base = 0.001 * k * ramp
        wobble = np.where((t > 12) & (t < 58), 0.004 * np.sin(3 * t + k), 0.0)
        cols[f"{p}.vr"] = base + (wobble if k else 0.0)
    (end, start, steady), _, _ = find_phases(pd.DataFrame(cols))
    # The lines are within 20 % of their 2-µs mean from about the end of the ramp; they
    # tangle (cross) between 12 and 58 µs, counted in 2-µs bins.
    assert 0.5 < end < 0.8
    assert 10 <= start <= 14 and 56 <= steady <= 60


@pytest.mark.integration
def test_gates_pass_on_the_ci_runs(family_run_res1, family_run_res2, fem_paper_run, fem_coarse_run, capsys):
    """The CI form of `make check`: the declared gates on the SPH family's resolutions 1 and 2
    (the levels `make check` judges, at their coarsest two) and FEM meshes 0.02 and 0.01 cm to
    10.95 µs, through the same command a user runs. The V&V 20
    gates need the finest three levels of each method, which CI does not run: they are
    listed NOT RUN (they fail nothing here, and `make check`, which has them, evaluates them);
    every other gate is evaluated."""
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(family_run_res1[1]),
                             "--sph", str(family_run_res2[1]), "--fem", str(fem_paper_run[1]),
                             "--fem", str(fem_coarse_run[1])])
    out = capsys.readouterr()
    assert code == 0, out.out + out.err
    gate_rows = [l for l in out.out.splitlines() if "| gate |" in l]
    assert "NOT EVALUATED" not in "".join(gate_rows) and "INCONCLUSIVE" not in "".join(gate_rows)
    for gate in ("validation.p8.ur", "validation.ke.ratio", "verification.plateau"):
        assert any(l.startswith(f"| {gate} |") and "**NOT RUN**" in l and "needs 3 levels per method" in l
                   for l in gate_rows), gate
    for gate in ("approach.p8.ur", "approach.p8.vr"):
        assert any(l.startswith(f"| {gate} |") and "**PASS**" in l for l in gate_rows), gate


def test_a_gate_that_cannot_be_evaluated_says_so_and_fails_only_the_strict_check(paper_run_res1, fem_paper_run,
                                                                                 capsys):
    """One SPH level: the approach gates cannot be evaluated, and say so. Counted by result
    (issue 41: "3 gate(s) failing" was printed where none FAILed): NOT EVALUATED is named and
    fails the check only with --strict (design §8's exit table); no FAIL, so exit 0 without."""
    args = ["check", "--case", str(PAPER), "--sph", str(paper_run_res1[1]), "--fem", str(fem_paper_run[1])]
    code = comparisons_main(args)
    out = capsys.readouterr()
    assert code == 0, out.out + out.err
    assert "needs a FEM run and two SPH levels" in out.out
    line = next(l for l in out.out.splitlines() if l.startswith("gates: "))
    assert " 0 FAIL " in line and "NOT EVALUATED" in line and "NOT RUN" in line      # every result counted
    assert "not failing the check without --strict: " in out.err and "approach.p8.ur (NOT EVALUATED)" in out.err
    assert comparisons_main([*args, "--strict"]) == 1


def test_foreign_record_is_a_clear_error(tmp_path, capsys):
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(tmp_path)])
    assert code == 2
    assert "not a run record" in capsys.readouterr().err


def _copy_record(src, dst, edit):
    """A copy of a run record whose summary.json is changed by `edit(summary)`."""
    import json
    import shutil

    shutil.copytree(src, dst)
    summary = json.loads((dst / "summary.json").read_text())
    edit(summary)
    (dst / "summary.json").write_text(json.dumps(summary))
    return dst


def test_model_difference_names_the_key_and_both_values():
    from comparisons.vv.models import model_difference

    here = {"material.density": 2.5, "material.pressure_cutoff": "-inf", "geometry.shape": "cylinder"}
    assert model_difference(dict(here), here) is None
    # Relative 1e-12 is the rounding a unit conversion may leave; 1e-9 is a different model.
    assert model_difference(dict(here, **{"material.density": 2.5 * (1 + 1e-14)}), here) is None
    assert "'material.density'" in model_difference(dict(here, **{"material.density": 2.5 * (1 + 1e-9)}), here)
    diff = model_difference(dict(here, **{"material.pressure_cutoff": 0.0}), here)
    assert diff == "key 'material.pressure_cutoff' is 0.0 there and '-inf' here"
    assert model_difference({k: v for k, v in here.items() if k != "geometry.shape"}, here) == \
        "key 'geometry.shape' is absent there and 'cylinder' here"


def test_records_of_different_physical_models_are_refused(paper_run_res1, fem_paper_run, tmp_path, capsys):
    """design §6: records of different physical models are never compared (exit 2)."""
    sph, fem = paper_run_res1[1], fem_paper_run[1]

    def denser(summary):
        summary["resolved_case"]["values"]["material.density"] *= 1.01

    # An SPH record of another density than the case file.
    other = _copy_record(sph, tmp_path / "sph_denser", denser)
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(other), "--fem", str(fem)])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{other} solves a different physical model than {PAPER}: key 'material.density'" in err
    # A FEM record of another density than the SPH record it is compared with.
    other = _copy_record(fem, tmp_path / "fem_denser", denser)
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(sph), "--fem", str(other)])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{other} solves a different physical model than {sph}: key 'material.density'" in err
    # A record that does not say which model it solved cannot be compared either.
    other = _copy_record(sph, tmp_path / "sph_unknown", lambda s: s.pop("resolved_case"))
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(other), "--fem", str(fem)])
    assert code == 2 and "no resolved_case" in capsys.readouterr().err
    # Solver settings are not the physical model: another SPH Courant number is compared.
    other = _copy_record(sph, tmp_path / "sph_courant",
                         lambda s: s["resolved_case"]["values"].__setitem__("sph.courant", 0.2))
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(other), "--fem", str(fem)])
    assert code != 2 and "different physical model" not in capsys.readouterr().err


# The default method beside its controls, on the same levels: a control is caught by a gate it
# FAILs where the default does not. The r–z ones run on levels 2 and 4 of the r–z study's own
# lattice family (studies/rz.toml, spacing R/5.5 over 2 and 4: 370 and 1470 rings), the
# coarsest pair at which the gates' uncertainty is below the degradation of h = 1.5 spacings:
# on a family of spacing R/4 and R/8 its plateau (18 % off) carries U_val = 26 %, more than the
# error, and every gate is INCONCLUSIVE whatever the solution.
RZ_FAMILY = {"sph.geometry": "axisymmetric", "sph.layout": "lattice", "sph.t_end": 10.95, "sph.snapshots": [0.0]}
CONTROLS = {"default": (RZ_FAMILY, (2, 4)),
            "alpha4": (dict(RZ_FAMILY, **{"sph.av_alpha": 4.0, "sph.av_switch": "none"}), (2, 4)),
            "h15": (dict(RZ_FAMILY, **{"sph.h_factor": 1.5}), (2, 4)),
            # No r–z form: 3D, spacing R/4 (444 particles); its energy check stops it at once.
            "summation": ({"sph.density": "summation", "sph.layout": "lattice", "sph.spacing": 0.06,
                           "sph.t_end": 10.95, "sph.snapshots": [0.0]}, (1, 2))}


@pytest.fixture(scope="session")
def control_runs(tmp_path_factory):
    """The report's three negative controls and the default method on two levels of one
    lattice family over the comparison window (CONTROLS). The validation gates read records
    only and treat any family alike, so the constant α = 4 and h = 1.5 spacings run in r–z
    (design §4.8), which CI affords at levels the gates can resolve.
    Returns ({control: finished runs}, {control: levels that failed outright})."""
    from comparisons.vv.runs import load_run
    from impact.reading import read_summary
    from sph.run import run

    runs, failed = {}, {}
    for name, (change, levels) in CONTROLS.items():
        runs[name], failed[name] = [], []
        for k in levels:
            case = load_case(PAPER, dict(change, **{"sph.resolution": k}))
            rec = made_once(tmp_path_factory, f"control_{name}_{k}", lambda d: run(case, d / "run", quiet=True)) / "run"
            summary = read_summary(rec)
            if summary["status"] == "failed":      # stopped by its own energy check: caught already
                failed[name].append(f"res {k}: {summary['message']}")
                break
            runs[name].append(load_run(rec, "sph"))
    return runs, failed


@pytest.mark.integration
def test_no_negative_control_passes_every_validation_gate(control_runs, fem_paper_run, fem_coarse_run, paper_case):
    """A constant α = 4, h = 1.5 spacings and summation density, each on two levels, judged by
    the V&V 20 gates against the two FEM meshes (two levels each, so Fs = 3 on the change
    between them). At these levels every gate of the default method is INCONCLUSIVE, so "not PASS" would
    prove nothing: each control must FAIL a gate that the default, on the same levels, does
    not FAIL. A control a level of which fails outright (summation's energy check) is caught by
    that run's own checks."""
    from comparisons.vv.checks import negative_controls
    from comparisons.vv.runs import fem_levels, load_run

    runs, failed = control_runs
    fem = fem_levels([load_run(fem_paper_run[1], "fem"), load_run(fem_coarse_run[1], "fem")])
    judged = {name: rs for name, rs in runs.items() if not failed[name]}
    assert set(judged) >= {"default", "alpha4", "h15"}         # the ones that run to the end at CI's levels
    results = negative_controls(paper_case, judged, fem, min_levels=2)
    default = {r.id: r.status for r in results.pop("default")}
    for name, rs in results.items():
        assert len(rs) == 5 and all(r.status in ("PASS", "FAIL", "INCONCLUSIVE") for r in rs), [r.status for r in rs]
        caught = [r.id for r in rs if r.status == "FAIL" and default[r.id] != "FAIL"]
        assert caught, f"control {name} fails no gate the default passes: {[(r.id, r.status) for r in rs]}"
    assert failed["summation"], "summation density ran to the end at CI's first level"
    for name, why in failed.items():
        assert not why or "energy" in why[0], why   # a failure is a diagnosed one, never a crash


def test_a_control_whose_level_fails_outright_is_caught_and_the_others_are_grouped():
    """A study row `control_NAME_resK` whose run failed (its energy check stopped it) has no
    run: its control counts as caught, by the run's own checks; sensitivity rows are not
    controls."""
    from comparisons.vv.checks import controls_caught, group_controls

    rows = [("control_summation_res1", None, "failed: total energy changed by -5.09 %"),
            ("control_summation_res2", "run2", None), ("control_alpha4_res1", "a1", None), ("tension", "t", "f")]
    controls, failed = group_controls(rows)
    assert controls == {"summation": ["run2"], "alpha4": ["a1"]}
    assert failed == {"summation": ["control_summation_res1: failed: total energy changed by -5.09 %"]}
    assert controls_caught({"summation": [], "alpha4": []}, failed) == {"summation": True, "alpha4": False}


def _synthetic_study(path, name, factors, rows, metric="p8.ur"):
    """A study directory (study.json and study.csv, the columns studies/ writes) of the given
    rows: (solver, geometry or "", spacing cm, value, CPU s)."""
    import csv
    import json

    path.mkdir()
    (path / "study.json").write_text(json.dumps({"name": name, "solvers": ["sph", "fem"], "metrics": [metric],
                                                  "factors": factors, "one_at_a_time": {}}))
    with open(path / "study.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["solver", "status", "record", "row", *factors, "spacing_cm", "cpu_s", "wall_s", metric])
        for solver, geometry, h, v, cpu in rows:
            keys = [geometry if k == "sph.geometry" and solver == "sph" else "" for k in factors]
            w.writerow([solver, "complete", f"runs/{solver}/{h}", "", *keys, h, cpu, cpu, v])
    return path


def test_the_three_method_section_fits_cost_and_compares_the_sph_geometries_at_equal_spacing(tmp_path):
    """Levels built with exact laws, so every number of the section is known beforehand:
    FEM p8.ur = 0.06 − 0.1 h (first order: its Richardson estimate is 0.06 exactly), 3D SPH
    0.06 (1 + 2h) with CPU ∝ h^−3, r–z SPH 0.06 (1 − 2h) with CPU ∝ h^−2 at spacings 5 %
    coarser. The fitted exponents are the laws' (3.00, 2.00, to round-off), and at equal
    spacing 3D − r–z is
    (1 + 2h3)/(1 − 2hz) − 1. Without the other geometry the comparison says it cannot be made."""
    from comparisons.vv.checks import load_tolerances
    from comparisons.report.methods_section import section

    fem = [("fem", "", h, 0.06 - 0.1 * h, 10.0 * (0.005 / h) ** 2) for h in (0.02, 0.01, 0.005)]
    sph3 = [("sph", "", h, 0.06 * (1 + 2 * h), 100.0 * (0.01 / h) ** 3) for h in (0.04, 0.02, 0.01)]
    rz = [("sph", "axisymmetric", hz, 0.06 * (1 - 2 * hz), 5.0 * (0.0105 / hz) ** 2) for hz in (0.042, 0.021, 0.0105)]
    own = _synthetic_study(tmp_path / "rz", "rz", {"sph.geometry": ["axisymmetric"], "sph.resolution": [1, 2, 4],
                                                  "fem.element_size": ["0.02 cm", "0.01 cm", "0.005 cm"]}, rz + fem)
    other = _synthetic_study(tmp_path / "paper", "paper", {"sph.resolution": [1, 2, 4]}, sph3)
    settings = load_tolerances()["convergence"]
    lines, figs = section([own, other], settings, tmp_path / "out")
    md = "\n".join(lines)
    row = {line.split(" | ")[0].strip("| "): line for line in lines if line.startswith("| ")}
    assert "| 3.00 |" in row["3D SPH"] and "| 2.00 |" in row["r–z SPH"] and "| 2.00 |" in row["r–z FEM"]
    assert "0.06 ± " in row["r–z FEM"]                           # the exact Richardson estimate
    # What the levels cost to meet the curves is judged over every probe and window (the curves
    # section), not from this one metric: no cost column here.
    assert "run at" not in md and "What the curves cost" in md
    finest = next(line for line in lines if line.startswith("| p8.ur | 0.01 |"))
    assert f"{100 * ((1 + 0.02) / (1 - 0.021) - 1):+.2f} %" in finest and "| +2.00 % | -2.10 % |" in finest
    assert sum(line.startswith("| p8.ur | ") for line in lines) == 3
    assert figs[0][0].stat().st_size > 0 and "Three methods" in md
    alone, _ = section([own], settings, tmp_path / "out2")
    assert "Needs both SPH geometries" in "\n".join(alone) and "| 3D SPH | no study given has it |" in "\n".join(alone)


def test_the_clumping_table_finds_a_pair_drawn_together_and_a_particle_below_the_wall(paper_run_res1, tmp_path):
    """comparisons.analyses.dissipation.clumping reads a record's last snapshot: the nearest partner of
    each particle in units of the record's spacing, and the particles below the wall. Its
    negative control: in a copy of the CI run, one particle moved to 0.1 spacing from another
    and one below the wall; the nearest-partner minimum is then exactly that 0.1 (the run's
    own, at 10.95 µs, is above it: checked first, so the control is not vacuous), and one
    particle is below the wall."""
    import meshio

    from comparisons.analyses.dissipation import CLUMP, clumping
    from impact.reading import read_snapshots, read_summary

    _, z_min, below, nn, _, _ = clumping(paper_run_res1[1])
    assert below == 0 and z_min >= 0.0 and nn.min() > 0.1
    copy = _copy_record(paper_run_res1[1], tmp_path / "clumped", lambda s: None)
    vtu = read_snapshots(copy)[-1][1]
    mesh = meshio.read(vtu)
    spacing = read_summary(copy)["spacing"]
    mesh.points[0] = mesh.points[1] + [0.1 * spacing, 0.0, 0.0]
    mesh.points[2, 2] = -1e-3
    mesh.write(vtu)
    _, z_min, below, nn, _, _ = clumping(copy)
    assert below == 1 and z_min == -1e-3
    assert nn.min() == pytest.approx(0.1, rel=1e-6)           # float32 points, if the VTU keeps them
    assert np.count_nonzero(nn < CLUMP) >= 2


def test_the_late_shape_audit_finds_the_wall_impulse_in_the_axial_momentum(paper_run_res1, tmp_path):
    """comparisons/analyses/late_shape.py: the wall is the only external force, so P_z(t) − P_z(0) is
    ∫ wall.force dt, and the centre of mass follows ∫ P_z/m dt. The SPH's pair forces cancel
    to round-off and the leapfrog applies the wall force once per step; the history's
    trapezoid on its rows differs from the kicks' sum by about one row interval's share of the
    impulse, (max Δt_row / T)·|I|, which bounds the residual. Negative control: a copy whose
    recorded wall force is 1 % too large leaves a residual of 1 % of the impulse, above it."""
    from comparisons.analyses.late_shape import audit

    a = audit(paper_run_res1[1], "sph")
    h = pd.read_csv(paper_run_res1[1] / "history.csv")
    share = float(np.diff(h["t"]).max() / (h["t"].iloc[-1] - h["t"].iloc[0]))
    last = a["rows"][-1]
    impulse = abs(last["P_z_from_impulse"] - a["rows"][0]["P_z"]) / abs(a["rows"][0]["P_z"])
    assert impulse > 0.1          # the wall has taken a tenth of the momentum by 10.95 µs: not vacuous
    bound = share * impulse
    assert all(abs(r["momentum_residual"]) <= bound for r in a["rows"]), (bound, [r["momentum_residual"] for r in a["rows"]])
    # z_cm's residual is P_z's carried through ∫ dt/m: at most bound·u0·t.
    assert abs(last["z_cm"] - last["z_cm_from_impulse"]) <= bound * paper_run_res1[0].velocity * last["t"]
    assert 0.01 * impulse > 2 * bound           # the control below is outside the bound
    copy = _copy_record(paper_run_res1[1], tmp_path / "force", lambda s: None)
    hc = pd.read_csv(copy / "history.csv")
    hc["wall.force"] *= 1.01
    hc.to_csv(copy / "history.csv", index=False)
    worse = audit(copy, "sph")["rows"][-1]["momentum_residual"]
    assert abs(worse) > bound

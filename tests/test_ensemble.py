"""Ensemble members (impact/ensemble.py, design §6 "Ensembles"): member 0 is the case itself,
bit for bit; member k moves each free initial coordinate by at most ε·Δ with a draw seeded by
k, the same on every call; the constraints (axis, wall) hold; a study's [ensemble] makes every
run N members with a `member` column."""
from __future__ import annotations

import numpy as np
import pytest

from impact.case import CaseError, load_case
from impact.ensemble import perturbed
from studies.spec import StudyError, load_study

from .conftest import PAPER


def test_member_zero_is_an_unchanged_copy_and_a_member_moves_each_free_coordinate_within_its_bound():
    points = np.random.default_rng(0).uniform(0, 1, (500, 3))
    same = perturbed(points, 0.01, 0, 1e-9)
    assert same is not points and np.array_equal(same, points)
    held = np.zeros(points.shape, dtype=bool)
    held[:, 1] = True
    a = perturbed(points, 0.01, 3, 1e-9, held)
    move = a - points
    # The draw is uniform in ±ε·Δ = ±1e-11 cm (plus the round-off of adding it, < 1 ulp of 1).
    assert np.abs(move).max() <= 1e-11 + 2.3e-16 and np.count_nonzero(move[:, [0, 2]]) > 990
    assert (move[:, 1] == 0).all()
    assert np.array_equal(a, perturbed(points, 0.01, 3, 1e-9, held))        # seeded by k: reproducible
    assert not np.array_equal(a, perturbed(points, 0.01, 4, 1e-9, held))    # another member, another draw


def test_the_ensemble_keys_leave_member_zeros_hash_and_a_member_has_its_own():
    base = load_case(PAPER)
    assert load_case(PAPER, {"ensemble.perturbation": 1e-6}).hash("sph") == base.hash("sph")
    one, two = (load_case(PAPER, {"ensemble.member": k}) for k in (1, 2))
    assert len({base.hash("fem"), one.hash("fem"), two.hash("fem")}) == 3
    for key, value in (("ensemble.member", -1), ("ensemble.member", 1.5), ("ensemble.perturbation", 0.01),
                       ("ensemble.perturbation", 0.0)):
        with pytest.raises(CaseError, match=f"key '{key}' has value"):
            load_case(PAPER, {key: value})


def test_a_members_particles_and_nodes_keep_the_axis_and_the_wall():
    """r–z SPH: an axis particle keeps r = 0 and every particle y = 0; FEM: axis nodes keep
    r = 0 and wall nodes z = 0, and the elements' masses are those of the moved nodes (ρ0 times
    their volumes: the total mass moves by the perturbation's order, 1e-9, not more)."""
    from reference_fem.mesh import build_mesh
    from reference_fem.state import initial_state
    from sph.layout import build_rz_layout
    from sph.state import State

    case = load_case(PAPER, {"sph.geometry": "axisymmetric", "ensemble.member": 7})
    lay = build_rz_layout(case)
    s = State.initial(case, lay, 1.3 * lay.spacing, 1.0, ring_tracers=1)
    on_axis = lay.position[:, 0] == 0.0
    assert (s.x[on_axis, 0] == 0.0).all() and (s.x[:, 1] == 0.0).all()
    assert 0 < np.abs(s.x - lay.position).max() <= 1e-9 * lay.spacing * (1 + 1e-6)
    mesh = build_mesh(case)
    st = initial_state(case, mesh, case.rho0)
    x = st.x
    axis, wall = mesh.nodes[:, 0] == 0.0, mesh.nodes[:, 1] == 0.0
    assert (x[axis, 0] == 0.0).all() and (x[wall, 1] == 0.0).all()
    moved = np.abs(x - mesh.nodes).max()
    assert 0 < moved <= 1e-9 * min(mesh.element_size) * (1 + 1e-6)
    base = initial_state(load_case(PAPER), mesh, case.rho0)
    assert st.m_el.sum() == pytest.approx(base.m_el.sum(), rel=1e-8)
    assert st.m_el.sum() != base.m_el.sum()     # the masses are the moved elements'


def test_an_ensemble_table_makes_every_run_n_members(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(f'base = "{PAPER}"\nsolvers = ["sph", "fem"]\n[factors]\n"sph.resolution" = [1, 2]\n'
                    '[ensemble]\nmembers = 3\nperturbation = 1e-8\n')
    study = load_study(path)
    specs = study.runs()
    assert len(specs) == 3 * (2 + 1) and sorted({s.member for s in specs}) == [1, 2, 3]
    assert len({s.run_id for s in specs}) == len(specs)
    case = study.case_of(specs[1])
    assert case["ensemble.member"] == specs[1].member and case["ensemble.perturbation"] == 1e-8
    for body, words in (("members = 0", "'members' has value 0"), ("members = 2\nseed = 1", "unknown key 'seed'"),
                        ("members = 2\nperturbation = 0.1", "'perturbation' has value 0.1")):
        path.write_text(f'base = "{PAPER}"\n[ensemble]\n{body}\n')
        with pytest.raises(StudyError, match=words):
            load_study(path)


@pytest.mark.integration
@pytest.mark.parametrize("solver, options", [
    ("sph", {"sph.geometry": "axisymmetric", "sph.t_end": 2.0}),
    ("fem", {"fem.element_size": 0.02, "fem.t_end": 2.0})])
def test_the_same_member_is_the_same_run_and_two_members_differ_by_round_off(tmp_path, solver, options):
    """A member is reproducible bit for bit (its seed fixes its draw); two members start 1e-9
    spacings apart (2e-11 cm on the 0.02 cm mesh) and stay close over the impact's first 2 µs:
    p8 u_r within 1e-4 of its value, a hundredth of the 1 % between the study's levels, so
    the members sample round-off and not another solution. (The mesh grows the difference
    about a thousandfold in 2 µs: 2.4e-8 cm.)"""
    from impact.reading import read_history
    from reference_fem.run import run as fem_run
    from sph.run import run as sph_run

    run = sph_run if solver == "sph" else fem_run
    out = {}
    for name, member in (("a", 1), ("a_again", 1), ("b", 2)):
        run(load_case(PAPER, {**options, "ensemble.member": member}), tmp_path / name, quiet=True)
        out[name] = read_history(tmp_path / name)
    assert out["a"].equals(out["a_again"])
    a, b = out["a"]["p8.ur"].to_numpy(), out["b"]["p8.ur"].to_numpy()
    assert not np.array_equal(a, b)
    assert np.abs(a - b).max() <= 1e-4 * np.abs(a).max()


def test_a_member_and_a_record_from_before_the_ensemble_keys_solve_one_physical_model():
    """The ensemble keys are not the model (comparisons/vv/models.py): a member, and a record
    written before the keys existed, compare with the case; a changed model key still does not."""
    from comparisons.vv.models import model_difference, physical_model

    case = physical_model({"resolved_case": load_case(PAPER).to_dict()})
    member = physical_model({"resolved_case": load_case(PAPER, {"ensemble.member": 4}).to_dict()})
    resolved = load_case(PAPER).to_dict()
    resolved["values"] = {k: v for k, v in resolved["values"].items() if not k.startswith("ensemble.")}
    older = physical_model({"resolved_case": resolved})
    assert model_difference(case, member) is None and model_difference(older, member) is None
    tension = physical_model({"resolved_case": load_case(PAPER, {"material.pressure_cutoff": -1.0}).to_dict()})
    assert model_difference(case, tension).startswith("key 'material.pressure_cutoff'")


def test_a_study_section_gives_each_levels_ensemble_mean_and_spread_and_one_line_per_failed_ensemble(tmp_path):
    """comparisons/report/study_section.py on a study.csv written here: a level's members count as
    their mean (the convergence levels) and their spread, 2σ at 5 members or more and the
    range below; members that failed alike are one line of the failures table."""
    import csv
    import json

    from comparisons.vv.checks import load_tolerances
    from comparisons.report.study_section import method_levels, section

    cols = ["solver", "status", "record", "row", "member", "sph.resolution", "spacing_cm", "t_reached_us",
            "cpu_s", "p8.ur", "p8.vr", "message"]
    level_values = {(1, 0.04): [0.060, 0.061, 0.062, 0.063, 0.064, 0.065], (2, 0.02): [0.070, 0.071, 0.072, 0.073,
                                                                                          0.074, 0.075]}
    rows = []
    for (k, h), values in level_values.items():
        rows += [dict(solver="sph", status="complete", record=f"runs/sph/res{k}-member={m}", row="", member=m,
                      **{"sph.resolution": k}, spacing_cm=h, t_reached_us=10, cpu_s=1, **{"p8.ur": v, "p8.vr": 0.01},
                      message="") for m, v in enumerate(values, 1)]
    rows += [dict(solver="sph", status="complete", record=f"runs/sph/opt-member={m}", row="opt", member=m,
                  **{"sph.resolution": 2}, spacing_cm=0.02, t_reached_us=10, cpu_s=1, **{"p8.ur": v, "p8.vr": 0.01},
                  message="") for m, v in enumerate([0.070, 0.072, 0.077], 1)]
    rows += [dict(solver="sph", status="failed", record=f"runs/sph/bad-member={m}", row="bad", member=m,
                  **{"sph.resolution": 1}, spacing_cm=0.04, t_reached_us=5.0 + m, cpu_s=1, **{"p8.ur": "", "p8.vr": ""},
                  message="density <= 0") for m in (1, 2, 3)]
    with open(tmp_path / "study.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    (tmp_path / "study.json").write_text(json.dumps({
        "name": "s", "solvers": ["sph"], "t_end": "10 us", "metrics": ["p8.ur", "p8.vr"], "metric_time_us": None,
        "factors": {"sph.resolution": [1, 2]}, "one_at_a_time": {"opt": {"sph.kernel": "cubic_spline"}},
        "ensemble": {"members": 6, "perturbation": None}}))
    lines, _ = section(tmp_path, load_tolerances()["convergence"], tmp_path / "figures")
    # The levels are the members' means, 0.0625 and 0.0725.
    import pandas as pd
    df = pd.read_csv(tmp_path / "study.csv", dtype={"row": str}, keep_default_na=False,
                     na_values={c: [""] for c in ("spacing_cm", "cpu_s", "p8.ur", "p8.vr")})
    _, v, _ = method_levels(df[df["row"] == ""], "sph", "p8.ur")
    assert v == pytest.approx([0.0625, 0.0725])
    text = "\n".join(lines)
    sigma2 = 2.0 * np.std(level_values[(1, 0.04)], ddof=1)        # 2σ of 6 members 0.001 apart
    assert f"| SPH | 0.04 cm | 6 | {0.0625:.4g} ± {sigma2:.2g} |" in text
    assert f"| SPH | row `opt` | 3 | {0.073:.4g} ± {0.007:.2g} |" in text     # 3 members: the range
    failed = [line for line in lines if "runs/sph/bad-member=" in line]
    assert len(failed) == 1 and "and 2 more members" in failed[0] and "| 6–8 |" in failed[0]

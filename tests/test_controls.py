"""A model-error control that the headline gate must FAIL (design §6, "Negative controls";
../shared/VV.md "Controls"): tension allowed in the r–z SPH only (no cavitation cutoff), judged
against the unchanged FEM by the V&V 20 rule, on levels fixed before its runs: the r–z lattice
at resolutions 4 and 8 (spacing 0.0109 and 0.0054 cm), the finest two CI affords, against the
FEM on 0.01 and 0.005 cm, so that the reference is finer than what it judges (0.005 < 0.0054 cm)
as in the reports. Declared in studies/controls_rz.toml as `tension`, must_fail
["validation.p8.ur"]; the default scheme on the same levels is the comparison that shows the
gate FAILs the control for its model, not for its levels."""
import pytest

from impact.case import load_case

from .conftest import PAPER, T_COMPARE, made_once

RZ = {"sph.geometry": "axisymmetric", "sph.layout": "lattice", "sph.t_end": T_COMPARE, "sph.snapshots": [0.0]}
LEVELS = (4, 8)
DECLARED = {"tension": {"kind": "model", "must_fail": ["validation.p8.ur"]},
            "default": {"kind": "discretisation", "must_fail": []}}


def _levels(tmp_path_factory, name, change):
    from comparisons.vv.runs import load_run
    from sph.run import run

    out = []
    for k in LEVELS:
        case = load_case(PAPER, dict(RZ, **change, **{"sph.resolution": k}))
        rec = made_once(tmp_path_factory, f"ci_control_{name}_{k}", lambda d: run(case, d / "run", quiet=True)) / "run"
        out.append(load_run(rec, "sph"))
    return out


@pytest.fixture(scope="session")
def fem_fine_run(tmp_path_factory):
    """The FEM on 0.005 cm over the comparison window: the finer CI reference level."""
    from reference_fem.run import run

    case = load_case(PAPER, {"fem.t_end": T_COMPARE, "fem.element_size": 0.005})
    return made_once(tmp_path_factory, "fem_fine", lambda d: run(case, d / "run", quiet=True)) / "run"


@pytest.mark.integration
def test_tension_in_the_sph_only_fails_the_displacement_gate(tmp_path_factory, fem_paper_run, fem_fine_run,
                                                             paper_case):
    """The whole model-error interval of p8's displacement at 10.95 µs lies outside U_max = 5 %
    (|E| − U_val > U_max) for the tension control; the default scheme on the same levels is not
    FAILed by it."""
    from comparisons.vv.checks import control_outcome, negative_controls
    from comparisons.vv.runs import fem_levels, load_run

    fem = fem_levels([load_run(fem_paper_run[1], "fem"), load_run(fem_fine_run, "fem")])
    controls = {"tension": _levels(tmp_path_factory, "tension", {"material.pressure_cutoff": -float("inf")}),
                "default": _levels(tmp_path_factory, "default", {})}
    results = negative_controls(paper_case, controls, fem, min_levels=2, declared=DECLARED)
    gate = {name: next(r for r in rs if r.id == "validation.p8.ur") for name, rs in results.items()}
    t = gate["tension"]
    assert t.status == "FAIL", t.detail
    assert abs(t.E) - t.U_val > t.U_max                  # the rule, from the numbers checks.json keeps
    assert control_outcome("tension", results["tension"], declared=DECLARED) is True
    assert gate["default"].status != "FAIL", gate["default"].detail
    # The report's table says what each declaration asked and whether it was met.
    from comparisons.vv.checks import load_tolerances
    from comparisons.report.report import negative_controls_section

    rows = {line.split(" | ")[0].lstrip("| "): line
            for line in negative_controls_section(paper_case, controls, {}, fem, load_tolerances(), DECLARED)
            if line.startswith(("| tension ", "| default "))}
    assert rows["tension"].split(" | ")[3] == "validation.p8.ur" and rows["tension"].endswith("| yes |")
    assert rows["default"].split(" | ")[3] == "— (reported)" and rows["default"].endswith("| reported |")


def test_a_control_of_another_model_must_be_declared_a_model_control(fem_paper_run, paper_case, tmp_path):
    """The model-mismatch refusal stays for every comparison not marked as a model control: a
    tension run named a discretisation control is refused (ValueError naming the key)."""
    import json
    import shutil

    from comparisons.vv.checks import negative_controls
    from comparisons.vv.runs import load_run

    fem = load_run(fem_paper_run[1], "fem")
    # A record of the tension model: the FEM record with its cutoff changed (the check reads
    # the resolved case only).
    other = tmp_path / "tension"
    shutil.copytree(fem.path, other)
    s = json.loads((other / "summary.json").read_text())
    s["resolved_case"]["values"]["material.pressure_cutoff"] = -1e300
    (other / "summary.json").write_text(json.dumps(s))
    run = load_run(other, "fem")
    with pytest.raises(ValueError, match="material.pressure_cutoff"):
        negative_controls(paper_case, {"wider": [run]}, [fem], min_levels=1,
                          declared={"wider": {"kind": "discretisation", "must_fail": "any"}})
    negative_controls(paper_case, {"wider": [run]}, [fem], min_levels=1,
                      declared={"wider": {"kind": "model", "must_fail": []}})

"""The dissipation default's criteria as code (comparisons/analyses/dissipation.py: choose_default, the
README's "Dissipation" criteria in their order), on synthetic evidence: each criterion can
decide, each excludes what it must, and missing evidence or a tie is "cannot decide", never
a choice."""
import dataclasses

import pytest

from comparisons.analyses.dissipation import CRITERIA, Evidence, choose_default

GOOD_RUNS = {1: ("complete", 90.0, -0.003), 2: ("complete", 90.0, -0.002)}
ALL_INC = {"validation.p8.ur": "INCONCLUSIVE", "validation.p8.vr_1_5": "INCONCLUSIVE",
           "validation.ke.ratio": "INCONCLUSIVE", "verification.plateau": "INCONCLUSIVE"}
KE_FEM, KE_U = 0.98, 0.037


def option(form, **change):
    base = dict(long_runs=GOOD_RUNS, verdicts=ALL_INC, ke=0.95, classes=("monotone convergent", "oscillatory"),
                plateau_error=0.02, rz_verdicts=ALL_INC)
    base.update(change)
    return Evidence(form, **base)


def verdicts(**status):
    v = dict(ALL_INC)
    v.update({f"validation.{k}": s for k, s in status.items()})
    return v


def decide(*options, ke_fem=KE_FEM, ke_tie=KE_U):
    return choose_default(list(options), ke_fem, ke_tie, t_end=90.0)


def test_a_failed_long_run_excludes_an_option_that_is_best_on_every_later_criterion():
    # Criterion 1 comes first: the option best on verdicts, KE and plateau is out because one
    # of its runs failed on the way to 90 µs.
    best_later = dict(verdicts=verdicts(**{"p8.ur": "PASS", "p8.vr_1_5": "PASS"}), ke=0.98, plateau_error=0.0)
    chosen, lines = decide(option("a", long_runs={1: GOOD_RUNS[1], 2: ("failed", 50.0, -0.003)}, **best_later),
                           option("b"))
    assert chosen == "b"
    assert lines[0].startswith(f"criterion {CRITERIA[0]}") and "(a out)" in lines[0]
    # A run complete to a shorter end time of its own (60 µs) is neither a pass nor a failure.
    chosen, lines = decide(option("a", long_runs={1: GOOD_RUNS[1], 2: ("complete", 60.0, -0.0004)}, **best_later),
                           option("b"))
    assert chosen is None and lines[-1].startswith(f"criterion {CRITERIA[0]}: cannot decide, no record for a")


def test_energy_beyond_one_percent_excludes():
    chosen, lines = decide(option("a", long_runs={1: GOOD_RUNS[1], 2: ("complete", 90.0, 0.011)}, ke=0.98),
                           option("b"))
    assert chosen == "b" and "(a out)" in lines[1]


def test_verdicts_decide_fewer_fail_first_then_more_pass():
    two_pass = verdicts(**{"p8.ur": "PASS", "p8.vr_1_5": "PASS"})
    one_pass = verdicts(**{"p8.ur": "PASS"})
    three_pass_one_fail = verdicts(**{"p8.ur": "PASS", "p8.vr_1_5": "PASS", "ke.ratio": "FAIL"})
    three_pass_one_fail["verification.plateau"] = "PASS"
    assert decide(option("a", verdicts=two_pass), option("b", verdicts=one_pass))[0] == "a"
    chosen, lines = decide(option("b", verdicts=one_pass), option("c", verdicts=three_pass_one_fail))
    assert chosen == "b" and lines[-1].startswith(f"criterion {CRITERIA[2]}")


def test_kinetic_energy_decides_only_beyond_the_fem_uncertainty():
    # |ΔKE| 0.01 against 0.03: apart by 0.02, inside the FEM's U = 0.037, so criterion 4 keeps
    # both and the convergence class decides; with U = 0.01 the closer one wins at criterion 4.
    a = option("a", ke=0.97, classes=("oscillatory", "oscillatory"))
    b = option("b", ke=0.95, classes=("monotone convergent", "monotone convergent"))
    chosen, lines = decide(a, b)
    assert chosen == "b" and lines[-1].startswith(f"criterion {CRITERIA[4]}")
    chosen, lines = decide(a, b, ke_tie=0.01)
    assert chosen == "a" and lines[-1].startswith(f"criterion {CRITERIA[3]}")


def test_the_plateau_decides_last_and_only_beyond_its_own_uncertainty():
    # |−1 %| against |2 %|, each level set's U = 0.2 %: apart by 1 point, beyond √2 × 0.2 %.
    chosen, lines = decide(option("a", plateau_error=-0.01, plateau_u=0.002),
                           option("b", plateau_error=0.02, plateau_u=0.002))
    assert chosen == "a" and lines[-1].startswith(f"criterion {CRITERIA[5]}")
    # The same plateaux with U = 2 % each, or with a U not verified, are not told apart.
    for u in (0.02, None):
        chosen, lines = decide(option("a", plateau_error=-0.01, plateau_u=0.002),
                               option("b", plateau_error=0.02, plateau_u=u))
        assert chosen is None and lines[-1] == "cannot decide: a, b tie on every criterion"


def test_missing_evidence_or_a_full_tie_is_undecided():
    # A missing resolution-2 run: the study cannot say whether that option fails criterion 1.
    chosen, lines = decide(option("a", long_runs={1: GOOD_RUNS[1]}), option("b"))
    assert chosen is None and "cannot decide, no record for a" in lines[-1]
    # Missing lattice levels: undecided at the criterion that needs them.
    chosen, lines = decide(option("a", verdicts=None), option("b"))
    assert chosen is None and lines[-1].startswith(f"criterion {CRITERIA[2]}: cannot decide")
    # No verified FEM estimate of KE/KE0: criterion 4 has no reference.
    chosen, lines = decide(option("a"), option("b", ke=0.9), ke_fem=None, ke_tie=None)
    assert chosen is None and lines[-1].startswith(f"criterion {CRITERIA[3]}: cannot decide")
    # The same evidence twice: a tie on every criterion.
    chosen, lines = decide(option("a"), option("b"))
    assert chosen is None and lines[-1] == "cannot decide: a, b tie on every criterion"


def test_the_rz_verdicts_break_a_tie_of_the_first_six_and_their_absence_is_undecided():
    rz_pass = verdicts(**{"p8.ur": "PASS"})
    chosen, lines = decide(option("a"), option("b", rz_verdicts=rz_pass))
    assert chosen == "b" and lines[-1].startswith(f"criterion {CRITERIA[6]}")
    chosen, lines = decide(option("a", rz_verdicts=None), option("b", rz_verdicts=rz_pass))
    assert chosen is None and lines[-1] == f"criterion {CRITERIA[6]}: cannot decide, no record for a"


@pytest.mark.parametrize("worse", ["long_runs", "verdicts", "ke"])
def test_degrading_the_winner_on_one_criterion_hands_the_choice_to_the_other(worse):
    """A negative control of the rule: the winner of a two-option study, made worse on one
    criterion only, loses to the option it beat."""
    a = option("a", verdicts=verdicts(**{"p8.ur": "PASS"}), ke=0.98, plateau_error=0.01, plateau_u=0.001)
    # Against KE, the other option has a's verdicts, so that the KE criterion is reached.
    b = option("b", ke=0.96, verdicts=a.verdicts if worse == "ke" else ALL_INC, plateau_u=0.001)
    assert decide(a, b)[0] == "a"
    degraded = {"long_runs": {1: GOOD_RUNS[1], 2: ("failed", 30.0, 0.0)},
                "verdicts": verdicts(**{"p8.ur": "PASS", "ke.ratio": "FAIL"}),
                "ke": 0.5}[worse]
    assert decide(dataclasses.replace(a, **{worse: degraded}), b)[0] == "b"

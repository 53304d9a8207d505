"""Comparisons of run records: the paper's figures, metrics and the report (design §6).

ANALYSES names the analyses of particular questions, each one command with one entry point
(`main(argv, prog)`), reached as `jetbench analyse NAME ...` (or `python -m comparisons.MODULE`).
"""

# {name: (module, what it answers)}: `jetbench analyse NAME --help` gives each one's options.
ANALYSES = {
    "convergence": ("comparisons.vv.convergence", "classify convergence levels given as numbers or records"),
    "dissipation": ("comparisons.analyses.dissipation", "the SPH dissipation study's tables and decision (make dissipation-study)"),
    "erosion": ("comparisons.analyses.erosion", "the ALE body measures against the erosion threshold (make ale-erosion)"),
    "late-flow": ("comparisons.analyses.late_flow", "the late flow's integrals over windows: r–z SPH against the ALE while it holds (U_D with the ensemble)"),
    "late-shape": ("comparisons.analyses.late_shape", "which method's late shape is right: momentum, centre of mass, ledger"),
    "sheet-limits": ("comparisons.analyses.sheet_limits", "the impinging sheet's analytic limits per method: thickness R²/(2r), speed u0, a ballistic front"),
    "open-question": ("comparisons.analyses.open_question", "the open question's verdict: the v_r lines' disorder per window against the mesh, with its power (make tangling-study)"),
}

"""Studies (design §8 `python -m studies run`): a declared set of runs of both solvers on Dask
distributed, cached by case hash and code version, summarised in one table (study.csv),
figures and the report's "mesh versus particle" section.

study file (TOML) → `spec.expand` (one run per solver and factor combination) → `execute`
(Dask: each task runs one solver process on a worker, sends its record back) → records under
OUT/runs/ → `analysis` (study.csv, figures, study.md). The solvers stay separate processes;
this package reads their records as `comparisons/` does.
"""

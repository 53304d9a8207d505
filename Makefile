# jetbench: `make report` builds .venv, runs what is stale and writes reports/paper/;
# `make test` runs the test suite; `make bench` prints the performance table.
PYTHON3 ?= python3
VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
CASE    := cases/paper.toml
RUNS    := runs/paper
REPORT  := reports/paper
# Extra solver options for the runs below (e.g. SPH_ARGS="--checkpoint-every 500").
SPH_ARGS ?=
FEM_ARGS ?=

IMPACT_SRC      := $(wildcard impact/*.py)
SPH_SRC         := $(wildcard sph/*.py)
FEM_SRC         := $(wildcard reference_fem/*.py)
COMPARISONS_SRC := $(wildcard comparisons/*.py comparisons/*.toml)

.PHONY: all venv test report check bench clean-runs
all: report

$(STAMP): pyproject.toml
	$(PYTHON3) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@# Offscreen rendering (pyvista/VTK through EGL) needs Mesa's EGL; best effort, as
	@# figures fall back to matplotlib (and the report says so) when it is missing.
	@-if ! dpkg -s libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 >/dev/null 2>&1 \
	   && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	     (apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1) >/dev/null 2>&1 \
	     || echo "note: EGL libraries not installed; Fig. 6 will be drawn with matplotlib"; \
	 fi
	touch $@

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

# A run's stamp is written only when the solver exits 0 (status "complete", or for the FEM
# "element_inverted", its normal end), so a failed, interrupted or killed run is never taken
# as done, and the next `make report` runs it again.
$(RUNS)/sph.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RUNS)/sph $(SPH_ARGS)
	touch $@

# The finest SPH resolution the comparison gates use: resolution 2 over the FEM's window.
$(RUNS)/sph_res2.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RUNS)/sph_res2 --resolution 2 --t-end 10.95 $(SPH_ARGS)
	touch $@

$(RUNS)/fem.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem $(FEM_ARGS)
	touch $@

RUN_STAMPS := $(RUNS)/sph.done $(RUNS)/sph_res2.done $(RUNS)/fem.done
COMPARE    := --case $(CASE) --sph $(RUNS)/sph --sph $(RUNS)/sph_res2 --fem $(RUNS)/fem

$(REPORT)/report.md: $(RUN_STAMPS) $(COMPARISONS_SRC) $(IMPACT_SRC) | $(STAMP)
	$(PY) -m comparisons report $(COMPARE) --out $(REPORT)

report: $(REPORT)/report.md

# The gates on the full runs of `make report` (CI runs the same code path on short runs).
check: $(RUN_STAMPS) | $(STAMP)
	$(PY) -m comparisons check $(COMPARE)

bench: $(STAMP)
	$(PY) -m comparisons.bench

clean-runs:
	rm -rf runs

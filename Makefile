# jetbench: `make report` builds .venv, runs what is stale and writes reports/paper/;
# `make test` runs the test suite; `make bench` prints the performance table.
PYTHON3 ?= python3
VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
CASE    := cases/paper.toml
RUNS    := runs/paper
REPORT  := reports/paper

IMPACT_SRC      := $(wildcard impact/*.py)
SPH_SRC         := $(wildcard sph/*.py)
COMPARISONS_SRC := $(wildcard comparisons/*.py comparisons/*.toml)

.PHONY: all venv test report bench clean-runs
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

# A run's stamp is written only when the solver exits 0 (status "complete"), so a failed
# or interrupted run is never taken as done.
$(RUNS)/sph.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RUNS)/sph
	touch $@

$(REPORT)/figures.json: $(RUNS)/sph.done $(COMPARISONS_SRC) $(IMPACT_SRC) | $(STAMP)
	$(PY) -m comparisons report --case $(CASE) --sph $(RUNS)/sph --out $(REPORT)

report: $(REPORT)/figures.json

bench: $(STAMP)
	$(PY) -m sph.bench

clean-runs:
	rm -rf runs

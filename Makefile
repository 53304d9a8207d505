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

.PHONY: all venv test test-slow report check bench dissipation-study ale-study study clean-runs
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

# The slow tests (every SPH dissipation option on the paper case to 90 µs at resolutions 1
# and 2, about 15 minutes on 2 cores); not part of CI.
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# A run's stamp is written only when the solver exits 0 (status "complete", or for the FEM
# "element_inverted", its normal end), so a failed, interrupted or killed run is never taken
# as done, and the next `make report` runs it again.
$(RUNS)/sph.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RUNS)/sph $(SPH_ARGS)
	touch $@

# The convergence levels (SPEC §6) over the comparison window: SPH resolutions 2 and 4 (the
# 90 µs run above is resolution 1), FEM meshes 0.02 and 0.005 cm (the paper mesh, 0.01 cm,
# runs to its first inverted element below). Resolution 2 runs on to 60 µs, the end of the
# paper's tangling window (comparisons/tangling.py); `make SPH_T_END_4=60 report` takes
# resolution 4 there too (20 to 50 minutes on 2 cores).
SPH_T_END_2 := 60

$(RUNS)/sph_res%.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RUNS)/sph_res$* --resolution $* --t-end $(or $(SPH_T_END_$*),10.95) $(SPH_ARGS)
	touch $@

$(RUNS)/fem.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem $(FEM_ARGS)
	touch $@

$(RUNS)/fem_%.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem_$* --set fem.element_size=$* --t-end 10.95 $(FEM_ARGS)
	touch $@

# The ALE mesh reference (SPEC §5 ALE) on the paper mesh, to 90 µs (about 4 minutes on 2
# cores); `make ale-study` adds the 0.02 and 0.005 cm meshes (the report's ALE sections
# read them when present; the 0.005 cm mesh takes about 35 minutes).
$(RUNS)/fem_ale.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem_ale --set fem.mode=ale --quiet $(FEM_ARGS)
	touch $@

$(RUNS)/fem_ale_%.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem_ale_$* --set fem.mode=ale --set fem.element_size=$* --quiet $(FEM_ARGS)
	touch $@

ALE_STUDY := $(RUNS)/fem_ale_0.02.done $(RUNS)/fem_ale_0.005.done
ale-study: $(ALE_STUDY)

# The sensitivity rows (SPEC §6): one factor changed from the default case at 1472
# particles over the comparison window; rows that change the physical model get a FEM run
# of that model on the paper mesh (FEM_SET_<row>).
SENS_ROWS := tension bilateral_wall av_constant av_morris_monaghan av_morris_monaghan_balsara \
             kernel_cubic kernel_wendland h_factor_1.5 summation_density
SET_tension                    := material.pressure_cutoff=-inf
SET_bilateral_wall             := impact.wall=bilateral
SET_av_constant                := sph.av_switch=none
SET_av_morris_monaghan         := sph.av_switch=morris_monaghan
SET_av_morris_monaghan_balsara := sph.av_switch=morris_monaghan_balsara
SET_kernel_cubic               := sph.kernel=cubic_spline
SET_kernel_wendland            := sph.kernel=wendland_c2
SET_h_factor_1.5               := sph.h_factor=1.5
SET_summation_density          := sph.density=summation
FEM_SET_tension                := material.pressure_cutoff=-inf
FEM_SET_bilateral_wall         := impact.wall=bilateral
SENS := $(RUNS)/sensitivity

$(SENS)/%.done: $(CASE) $(SPH_SRC) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(SENS)/$*
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(SENS)/$*/sph --t-end 10.95 --set $(SET_$*) --quiet
	$(if $(FEM_SET_$*),$(PY) -m reference_fem run $(CASE) --out $(SENS)/$*/fem --t-end 10.95 --set $(FEM_SET_$*) --quiet)
	touch $@

RUN_STAMPS  := $(RUNS)/sph.done $(RUNS)/sph_res2.done $(RUNS)/sph_res4.done \
               $(RUNS)/fem.done $(RUNS)/fem_0.02.done $(RUNS)/fem_0.005.done $(RUNS)/fem_ale.done
SENS_STAMPS := $(SENS_ROWS:%=$(SENS)/%.done)
COMPARE     := --case $(CASE) --sph $(RUNS)/sph --sph $(RUNS)/sph_res2 --sph $(RUNS)/sph_res4 \
               --fem $(RUNS)/fem_0.005 --fem $(RUNS)/fem --fem $(RUNS)/fem_0.02 --ale $(RUNS)/fem_ale \
               $(foreach m,0.02 0.005,$(if $(wildcard $(RUNS)/fem_ale_$(m).done),--ale $(RUNS)/fem_ale_$(m)))

# The paper study (studies/paper.toml) on Dask distributed: a LocalCluster of one worker per
# core, or a cluster with STUDY_ARGS="--scheduler tcp://HOST:8786" (README "Studies"). A
# second `make study` reruns only what changed; the report's mesh-versus-particle section
# reads its study.csv when it is there.
PAPER_STUDY := runs/study_paper
study: $(STAMP)
	$(PY) -m studies run studies/paper.toml --out $(PAPER_STUDY) $(STUDY_ARGS)

$(REPORT)/report.md: $(RUN_STAMPS) $(SENS_STAMPS) $(COMPARISONS_SRC) $(IMPACT_SRC) $(wildcard $(ALE_STUDY)) \
                     $(wildcard $(PAPER_STUDY)/study.csv) | $(STAMP)
	$(PY) -m comparisons report $(COMPARE) --sensitivity $(SENS) \
	    $(if $(wildcard $(PAPER_STUDY)/study.csv),--study $(PAPER_STUDY)) --out $(REPORT)

report: $(REPORT)/report.md

# The gates on the full runs of `make report` (CI runs the same code path on short runs).
check: $(RUN_STAMPS) | $(STAMP)
	$(PY) -m comparisons check $(COMPARE)

# The study behind the SPH dissipation default (README "Artificial viscosity"): every
# sph.av_switch option on the paper case to 90 µs at resolutions 1 and 2, and to 10.95 µs at
# resolution 4, then one table of the quantities that decide (about 40 minutes on 2 cores).
AV_OPTIONS := none morris_monaghan balsara morris_monaghan_balsara
STUDY      := runs/dissipation
dissipation-study: $(RUNS)/fem.done $(RUNS)/fem_0.02.done $(RUNS)/fem_0.005.done | $(STAMP)
	@mkdir -p $(STUDY)
	@for av in $(AV_OPTIONS); do for res in 1 2 4; do d=$(STUDY)/$$av.res$$res; \
	   t=$$( [ $$res = 4 ] && echo "--t-end 10.95" ); \
	   [ -f $$d/summary.json ] || $(PY) -m sph run $(CASE) --out $$d --resolution $$res $$t \
	     --set sph.av_switch=$$av --quiet || exit 1; done; done
	$(PY) -m comparisons.quantities --case $(CASE) $(STUDY)/*.res* $(RUNS)/fem_0.005 $(RUNS)/fem $(RUNS)/fem_0.02

bench: $(STAMP)
	$(PY) -m comparisons.bench

clean-runs:
	rm -rf runs

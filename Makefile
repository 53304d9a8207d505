# jetbench: `make report` builds .venv, runs what is stale and writes reports/paper/ (and
# reports/rz/, the same comparison with the SPH in r–z);
# `make test` runs the test suite; `make bench` prints the performance table.
PYTHON3 ?= python3
VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
STUDIES_SRC := $(wildcard studies/*.py)
CASE    := cases/paper.toml
RUNS    := runs/paper
REPORT  := reports/paper
PAPER_STUDY := runs/study_paper
# Extra solver options for the runs below (e.g. SPH_ARGS="--checkpoint-every 500").
SPH_ARGS ?=
FEM_ARGS ?=

IMPACT_SRC      := $(wildcard impact/*.py)
SPH_SRC         := $(wildcard sph/*.py)
FEM_SRC         := $(wildcard reference_fem/*.py)
COMPARISONS_SRC := $(wildcard comparisons/*.py comparisons/*/*.py comparisons/*.toml)

.PHONY: all venv constraints test test-fast test-slow report check bench dissipation-study ale-study ale-ensemble ale-erosion late-flow late-study bench-late tangling-study study sph3d-late fem-fine step-audit clean-runs
all: report

# The library versions the tests and the tolerances were obtained with (`make constraints`
# refreshes them); `pip install .` without them may change the bytes, never the verdicts.
CONSTRAINTS := constraints.txt
# Debian packages: Mesa's EGL for offscreen rendering (pyvista/VTK), and Chromium for the
# report page's browser test (tests/test_report_page.py).
DEBIAN_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 chromium

$(STAMP): pyproject.toml $(CONSTRAINTS)
	$(PYTHON3) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c $(CONSTRAINTS) -e '.[render,study,test]'
	@# The Numba kernels into their cache, two solvers at a time (about 40 s on 2 cores).
	$(PY) -m jetbench compile --jobs 2
	@# Best effort where this is not root: figures fall back to matplotlib (and the report
	@# says so) without EGL, and the browser test says chromium is missing.
	@-if ! dpkg -s $(DEBIAN_PACKAGES) >/dev/null 2>&1 \
	   && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	     (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(DEBIAN_PACKAGES)) >/dev/null 2>&1 \
	     || echo "note: not installed: some of $(DEBIAN_PACKAGES)"; \
	 fi
	touch $@

venv: $(STAMP)

# A fresh venv without the constraints, its versions written to constraints.txt; then run
# `make test` (and `make check`) on them before committing the file.
constraints:
	rm -rf .venv-constraints
	$(PYTHON3) -m venv .venv-constraints
	.venv-constraints/bin/python -m pip install -q --upgrade pip
	.venv-constraints/bin/python -m pip install -q -e '.[render,study,test]'
	{ echo "# The versions make venv installs and CI tests (make constraints writes this file)."; \
	  .venv-constraints/bin/python -m pip freeze --exclude-editable; } > $(CONSTRAINTS)
	rm -rf .venv-constraints

# The tests spread over the host's cores (pytest-xdist: one process per core, each run's
# Numba kernels on one thread). Most of the suite is serial work (subprocesses, clusters,
# compiling), which leaves all cores but one idle in a single process. `TEST_JOBS=0` runs it
# in one process.
TEST_JOBS ?= $(shell nproc 2>/dev/null || echo 2)
XDIST     := -n $(TEST_JOBS) --dist worksteal

test: $(STAMP)
	NUMBA_NUM_THREADS=1 $(PY) -m pytest -q $(XDIST)

# The edit loop (about 30 s on 2 cores): every test but the whole runs, clusters, subprocesses and
# the browser (marker `integration`, given by tests/conftest.py to every test of a whole-run
# fixture), which `make test` and CI run too.
test-fast: $(STAMP)
	NUMBA_NUM_THREADS=1 $(PY) -m pytest -q $(XDIST) -m "not slow and not integration"

# The slow tests (every SPH dissipation option on the paper case to 90 µs at resolutions 1
# and 2, about 25 minutes on 2 cores); not part of CI.
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# A run's stamp is written only when the solver exits 0 (status "complete", or for the FEM
# "element_inverted", its normal end), so a failed, interrupted or killed run is never taken
# as done, and the next `make report` runs it again.
$(RUNS)/sph.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RUNS)/sph --overwrite $(SPH_ARGS)
	touch $@

# The long runs behind the figures of the whole flow: resolution 1 to 90 µs (above) and
# resolution 2 to 60 µs, the end of the paper's tangling window (comparisons/analyses/tangling.py).
# The convergence levels and the sensitivity rows are the study's (studies/paper.toml,
# below), not runs of this file.
$(RUNS)/sph_res2.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RUNS)/sph_res2 --overwrite --resolution 2 --t-end 60 $(SPH_ARGS)
	touch $@

$(RUNS)/fem.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem --overwrite $(FEM_ARGS)
	touch $@

# The ALE mesh reference (design §5 ALE) on the paper mesh, to 90 µs (about 4 minutes on 2
# cores); `make ale-study` adds the 0.02 and 0.005 cm meshes (the report's ALE sections
# read them when present; the 0.005 cm mesh takes about 35 minutes).
$(RUNS)/fem_ale.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem_ale --overwrite --set fem.mode=ale --quiet $(FEM_ARGS)
	touch $@

$(RUNS)/fem_ale_%.done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(RUNS)/fem_ale_$* --overwrite --set fem.mode=ale --set fem.element_size=$* --quiet $(FEM_ARGS)
	touch $@

ALE_STUDY := $(RUNS)/fem_ale_0.02.done $(RUNS)/fem_ale_0.005.done
ale-study: $(ALE_STUDY)

# The r–z SPH's runs (below), which both reports read.
RZ_RUNS   := runs/rz
RZ_STUDY  := runs/study_rz
RZ_REPORT := reports/rz
RZ_LONG   := $(RZ_RUNS)/sph_res4.done $(RZ_RUNS)/sph_res8.done
# The late flow's levels to 90 µs (design §6 "The late flow"; resolution 16 about an hour on 2 cores,
# design §9):
# the r–z report's late-flow table and `make late-flow`.
RZ_LATE   := $(RZ_RUNS)/sph_res2.done $(RZ_LONG) $(RZ_RUNS)/sph_res16.done
comma := ,
space := $(empty) $(empty)

RUN_STAMPS  := $(RUNS)/sph.done $(RUNS)/sph_res2.done $(RUNS)/fem.done $(RUNS)/fem_ale.done

# The mesh reference both reports judge the SPH against (studies/reference.toml: the Lagrangian
# FEM on 0.01, 0.005 and 0.0025 cm to its first inverted element, the ALE FEM on 0.02, 0.01 and
# 0.005 cm to t_ref; about 15 minutes on 2 cores). `make fem-fine` adds the 0.00125 cm mesh
# (studies/reference_fine.toml), which the reports then read as a fourth Lagrangian level.
REF_STUDY  := runs/study_reference
FINE_STUDY := runs/study_reference_fine
REFERENCE   = --reference $(REF_STUDY) $(if $(wildcard $(FINE_STUDY)/study.csv),--reference $(FINE_STUDY))
$(REF_STUDY)/study.csv: studies/reference.toml $(CASE) $(FEM_SRC) $(IMPACT_SRC) $(STUDIES_SRC) | $(STAMP)
	$(PY) -m studies run studies/reference.toml --out $(REF_STUDY) $(STUDY_ARGS)

fem-fine: | $(STAMP)
	$(PY) -m studies run studies/reference_fine.toml --out $(FINE_STUDY) $(STUDY_ARGS)

# Which elements set the Lagrangian FEM's step (reference_fem/step_audit.py) on the reference's
# three meshes; the README's "The mesh reference" quotes it.
step-audit: | $(STAMP)
	@for m in 0.01 0.005 0.0025; do echo "== $$m cm"; \
	  $(PY) -m reference_fem.step_audit $(CASE) --set fem.element_size=$$m --t-end 25.5 --every 2000 | tail -3; done

# The 3D family past 10.95 µs (studies/late_3d.toml: lattice resolutions 1, 2, 4 to t_ref;
# the time it takes is in the README); the paper report reads it for its last two curve windows
# when it is there.
LATE_3D := runs/study_late_3d
sph3d-late: | $(STAMP)
	$(PY) -m studies run studies/late_3d.toml --out $(LATE_3D) $(STUDY_ARGS)

COMPARE     = --case $(CASE) --sph $(RUNS)/sph --sph $(RUNS)/sph_res2 --fem $(RUNS)/fem --ale $(RUNS)/fem_ale \
               $(foreach m,0.02 0.005,$(if $(wildcard $(RUNS)/fem_ale_$(m).done),--ale $(RUNS)/fem_ale_$(m))) \
               --study $(PAPER_STUDY) $(REFERENCE) $(if $(wildcard $(LATE_3D)/study.csv),--late-study $(LATE_3D))

# The paper study (studies/paper.toml) on Dask distributed: the convergence levels and the
# sensitivity rows the report's tables and checks read through its study.csv. A LocalCluster
# of one worker per core, or a cluster with STUDY_ARGS="--scheduler tcp://HOST:8786" (README
# "Studies"). The study reuses every record whose case and solver code are unchanged, so a
# rerun after a change to the report or to one solver runs only what changed (about 12
# minutes on 2 cores from nothing).
$(PAPER_STUDY)/study.csv: studies/paper.toml $(CASE) $(SPH_SRC) $(FEM_SRC) $(IMPACT_SRC) $(STUDIES_SRC) | $(STAMP)
	$(PY) -m studies run studies/paper.toml --out $(PAPER_STUDY) $(STUDY_ARGS)

study: $(STAMP)
	$(PY) -m studies run studies/paper.toml --out $(PAPER_STUDY) $(STUDY_ARGS)

# The late flow's results where they have been made (make ale-ensemble, make tangling-study):
# the mesh reference's horizon t_ref and the open question's verdict.
TANGLING_RESULT := reports/tangling/result.json
LATE_FLOW = $(foreach d,$(ALE_ENSEMBLES),$(if $(wildcard $(d)/study.csv),--ale-ensemble $(d))) \
            $(if $(wildcard $(TANGLING_RESULT)),--tangling $(TANGLING_RESULT))

# The paper report also sets the 3D SPH beside the r–z SPH of the r–z study (its three-method
# section) and the r–z long runs beside the 3D ones (the whole-flow table at 85 µs).
$(REPORT)/report.md: $(RUN_STAMPS) $(PAPER_STUDY)/study.csv $(RZ_STUDY)/study.csv $(REF_STUDY)/study.csv $(RZ_LONG) \
                     $(COMPARISONS_SRC) $(IMPACT_SRC) $(wildcard $(ALE_STUDY)) $(wildcard $(TANGLING_RESULT)) | $(STAMP)
	$(PY) -m comparisons report $(COMPARE) --other-study $(RZ_STUDY) $(foreach r,$(RZ_LONG:.done=),--beside $(r)) \
	  $(LATE_FLOW) --out $(REPORT)

report: $(REPORT)/report.md $(RZ_REPORT)/report.md

# The same comparison at one dimension (design §4.8): the r–z SPH's levels (studies/rz.toml, to
# t_ref) and its controls (studies/controls_rz.toml, over the comparison window) against the same
# mesh reference, and the paper layout in r–z at resolutions 4 and 8 to 90 µs as its long runs
# (1 and 10 minutes): reports/rz/.
$(RZ_RUNS)/sph_res%.done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RZ_RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(RZ_RUNS)/sph_res$* --overwrite --resolution $* --set sph.geometry=axisymmetric \
	  --set sph.layout=paper --quiet $(SPH_ARGS)
	touch $@

$(RZ_STUDY)/study.csv: studies/rz.toml $(CASE) $(SPH_SRC) $(IMPACT_SRC) $(STUDIES_SRC) | $(STAMP)
	$(PY) -m studies run studies/rz.toml --out $(RZ_STUDY) $(STUDY_ARGS)

RZ_CONTROLS := runs/study_controls_rz
$(RZ_CONTROLS)/study.csv: studies/controls_rz.toml $(CASE) $(SPH_SRC) $(IMPACT_SRC) $(STUDIES_SRC) | $(STAMP)
	$(PY) -m studies run studies/controls_rz.toml --out $(RZ_CONTROLS) $(STUDY_ARGS)

RZ_COMPARE = --case $(CASE) $(foreach r,$(RZ_LONG:.done=),--sph $(r)) --fem $(RUNS)/fem \
	  --ale $(RUNS)/fem_ale $(foreach m,0.02 0.005,$(if $(wildcard $(RUNS)/fem_ale_$(m).done),--ale $(RUNS)/fem_ale_$(m))) \
	  --study $(RZ_STUDY) --controls $(RZ_CONTROLS) $(REFERENCE)
$(RZ_REPORT)/report.md: $(RZ_LATE) $(RUN_STAMPS) $(RZ_STUDY)/study.csv $(RZ_CONTROLS)/study.csv $(REF_STUDY)/study.csv \
                        $(PAPER_STUDY)/study.csv $(COMPARISONS_SRC) $(IMPACT_SRC) $(wildcard $(TANGLING_RESULT)) | $(STAMP)
	$(PY) -m comparisons report $(RZ_COMPARE) --beside $(RUNS)/sph --beside $(RUNS)/sph_res2 --other-study $(PAPER_STUDY) \
	  $(LATE_FLOW) $(foreach r,$(RZ_LATE:.done=),--late-flow $(r)) --out $(RZ_REPORT)

# The gates on the full runs of `make report` (CI runs the same code path on short runs).
# Every record behind the report keeps the record contract (impact/contract.py, checked by
# impact/record_check.py), then the gates.
check: $(RUN_STAMPS) $(PAPER_STUDY)/study.csv $(RZ_STUDY)/study.csv $(RZ_CONTROLS)/study.csv $(REF_STUDY)/study.csv \
       $(RZ_LONG) | $(STAMP)
	$(PY) -m impact.record_check $(RUNS)/sph $(RUNS)/sph_res2 $(RUNS)/fem $(RUNS)/fem_ale \
	  $(foreach m,0.02 0.005,$(if $(wildcard $(RUNS)/fem_ale_$(m).done),$(RUNS)/fem_ale_$(m))) \
	  $(wildcard $(PAPER_STUDY)/runs/sph/* $(PAPER_STUDY)/runs/fem/* $(REF_STUDY)/runs/fem/*)
	$(PY) -m comparisons check --strict $(COMPARE)
	$(PY) -m comparisons check --strict $(RZ_COMPARE)

# The study behind the SPH dissipation default (README "Dissipation"): every option (the four
# sph.av_switch forms of the artificial viscosity, and sph.dissipation = riemann, delta_sph)
# on the paper case to 90 µs at resolutions 1 and 2, on the lattice family in 3D (1, 2, 4) and
# r–z (1, 2, 4, 8, 16) to 10.95 µs, and in r–z uniaxial strain (1, 2, 4) to 1.4 µs; then the
# tables and the decision by the README's criteria (comparisons/analyses/dissipation.py), the validation
# gates against the paper study's FEM levels of the default model (3 to 4 hours on 2 cores).
AV_OPTIONS   := none morris_monaghan balsara morris_monaghan_balsara
DISSIPATIONS := riemann delta_sph
STUDY        := runs/dissipation
LATTICE      := --set sph.layout=lattice --set "sph.snapshots=[0.0]" --t-end 10.95
RZ           := --set sph.geometry=axisymmetric
dissipation-study: $(REF_STUDY)/study.csv | $(STAMP)
	@mkdir -p $(STUDY)
	@for o in $(AV_OPTIONS) $(DISSIPATIONS); do \
	   case " $(DISSIPATIONS) " in *" $$o "*) opt="--set sph.dissipation=$$o";; *) opt="--set sph.av_switch=$$o";; esac; \
	   for run in "$$o.res1 --resolution 1" "$$o.res2 --resolution 2" \
	              "lattice.$$o.res1 --resolution 1 $(LATTICE)" "lattice.$$o.res2 --resolution 2 $(LATTICE)" \
	              "lattice.$$o.res4 --resolution 4 $(LATTICE)" \
	              "rz.$$o.res1 --resolution 1 $(LATTICE) $(RZ)" "rz.$$o.res2 --resolution 2 $(LATTICE) $(RZ)" \
	              "rz.$$o.res4 --resolution 4 $(LATTICE) $(RZ)" "rz.$$o.res8 --resolution 8 $(LATTICE) $(RZ)" \
	              "rz.$$o.res16 --resolution 16 $(LATTICE) $(RZ)" \
	              "uniaxial.$$o.res1 --resolution 1 --t-end 1.4 $(RZ) --set sph.uniaxial_strain=true" \
	              "uniaxial.$$o.res2 --resolution 2 --t-end 1.4 $(RZ) --set sph.uniaxial_strain=true" \
	              "uniaxial.$$o.res4 --resolution 4 --t-end 1.4 $(RZ) --set sph.uniaxial_strain=true"; do \
	     set -- $$run; d=$(STUDY)/$$1; shift; \
	     [ -f $$d/summary.json ] || eval $(PY) -m sph run $(CASE) --out $$d $$opt "$$@" --quiet || true; \
	   done; done
	@mkdir -p reports/dissipation
	$(PY) -m jetbench analyse dissipation --case $(CASE) --dir $(STUDY) --figures reports/dissipation \
	  $(foreach f,$(wildcard $(REF_STUDY)/runs/fem/element-size=*),--fem $(f)) \
	  | tee reports/dissipation/tables.md

# The mesh reference's horizon t_ref (design §5 "The horizon") and the late flow's U_ens (§6): ALE
# ensembles of 8 members on the 0.02 and 0.01 cm meshes to 90 µs and of 2 on 0.005 cm to 50 µs
# (with each mesh's ALE record, member 0): about 31 and 40 minutes on 2 cores; a second call
# resumes what is done.
ALE_ENSEMBLES := runs/study_ale_ensemble runs/study_ale_ensemble_fine
ale-ensemble: | $(STAMP)
	$(PY) -m studies run studies/ale_ensemble.toml --out runs/study_ale_ensemble $(STUDY_ARGS)
	$(PY) -m studies run studies/ale_ensemble_fine.toml --out runs/study_ale_ensemble_fine $(STUDY_ARGS)

# The late body measures against the erosion threshold fem.ale_erosion_dt_ratio 0.01 / 0.02 / 0.04
# on the paper mesh, set against its ensemble (about 12 minutes on 2 cores after ale-ensemble).
ale-erosion: $(RUNS)/fem_ale.done | $(STAMP)
	$(PY) -m studies run studies/ale_erosion.toml --out runs/study_ale_erosion $(STUDY_ARGS)
	$(PY) -m jetbench analyse erosion --ale $(RUNS)/fem_ale --study runs/study_ale_erosion \
	  --ensemble runs/study_ale_ensemble $(if $(wildcard $(TANGLING_RESULT)),--tangling $(TANGLING_RESULT)) \
	  --out reports/erosion

# The late flow over windows (design §6 "The late flow", tolerances.toml [late_flow]): the r–z
# paper layout at resolutions 2, 4, 8 and 16 to 90 µs (16: about an hour on 2 cores) against
# the ALE levels 0.02, 0.01 and 0.005 cm to 90 µs (make ale-study), with U_ens from the ALE
# ensembles where `make ale-ensemble` has run them (each window from the finest mesh whose members reach its end);
# then the impinging sheet's analytic limits for the r–z SPH, the 3D SPH (1472 particles and
# resolution 2) and the ALE (comparisons/analyses/sheet_limits.py): reports/late_flow/.
LATE_REPORT := reports/late_flow
late-flow: $(RZ_LATE) $(RUN_STAMPS) $(ALE_STUDY) | $(STAMP)
	@mkdir -p $(LATE_REPORT)
	$(PY) -m jetbench analyse late-flow $(foreach r,$(RZ_LATE:.done=),--sph $(r)) --ale $(RUNS)/fem_ale \
	  $(foreach m,0.02 0.005,--ale $(RUNS)/fem_ale_$(m)) \
	  $(foreach d,$(ALE_ENSEMBLES),$(if $(wildcard $(d)/study.csv),--ale-study $(d))) --out $(LATE_REPORT)
	$(PY) -m jetbench analyse sheet-limits --case $(CASE) \
	  --family "r–z SPH=$(subst $(space),$(comma),$(RZ_LATE:.done=))" --family "3D SPH=$(RUNS)/sph,$(RUNS)/sph_res2" \
	  --family "ALE=$(RUNS)/fem_ale_0.02,$(RUNS)/fem_ale,$(RUNS)/fem_ale_0.005" --out $(LATE_REPORT)/sheet

# The late flow with the r–z resolution 32 added (22,000 × 4 particles). Estimated, not measured:
# about 8 hours on 2 cores. Resolution 8 took 348 s at one thread (5,504 particles, 80,603
# steps); each doubling takes 4 times the particles and at least twice the steps, more where the
# particles held on the axis set the step after 60 µs (design §9).
late-study: $(RZ_RUNS)/sph_res32.done
	$(MAKE) late-flow RZ_LATE="$(RZ_LATE) $(RZ_RUNS)/sph_res32.done"

# The paper's open question measured and decided (design §6, "The open question: disorder and its
# power"), under the rule declared there before these runs: studies/disorder.toml (the r–z paper
# layout at resolutions 2, 4 and 8 and the 3D paper layout, 5 members each at the SPH's own
# velocity noise, to 60 µs; about 15 minutes on 2 cores), the r–z resolution 16 as the finest
# level (one run to 60 µs, about 40 minutes), the printed scheme's three forms at 1472 particles
# beside it (design §4.10: two stop early, which is their finding), and the mesh up to its
# horizon: studies/disorder_ale.toml (ALE 0.02 and 0.01 cm, 8 members each, to 40 µs; about 10
# minutes) and the ALE on 0.005 cm to 40 µs (about 10 minutes). The verdict in reports/tangling/
# (committed; `make report` reads it, and builds the reports again with it: their runs are
# reused, nothing patches a written report). About 1.5 hours on 2 cores in all.
DISORDER := runs/study_disorder
DISORDER_ALE := runs/study_disorder_ale
DISORDER_RZ16 := $(RUNS)/sph_rz_res16
DISORDER_ALE_FINE := $(RUNS)/fem_ale_0.005_t40
PRINTED_FORMS := paper_as_printed paper_printed_h_dimension paper_printed_normalised_kernel
$(DISORDER_RZ16).done: $(CASE) $(SPH_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m sph run $(CASE) --out $(DISORDER_RZ16) --overwrite --quiet --resolution 16 --t-end 60 \
	  --set sph.geometry=axisymmetric --set sph.layout=paper $(SPH_ARGS)
	touch $@
$(DISORDER_ALE_FINE).done: $(CASE) $(FEM_SRC) $(IMPACT_SRC) | $(STAMP)
	@mkdir -p $(RUNS)
	@rm -f $@
	$(PY) -m reference_fem run $(CASE) --out $(DISORDER_ALE_FINE) --overwrite --quiet --t-end 40 \
	  --set fem.mode=ale --set fem.element_size=0.005 $(FEM_ARGS)
	touch $@
tangling-study: $(DISORDER_RZ16).done $(DISORDER_ALE_FINE).done | $(STAMP)
	$(PY) -m studies run studies/disorder.toml --out $(DISORDER) $(STUDY_ARGS)
	$(PY) -m studies run studies/disorder_ale.toml --out $(DISORDER_ALE) $(STUDY_ARGS)
	$(foreach f,$(PRINTED_FORMS),$(PY) -m sph run $(CASE) --out $(RUNS)/sph_$(f) --overwrite --quiet --t-end 60 \
	  --set sph.formulation=$(f) --set sph.max_energy_error=1000 $(SPH_ARGS) || true;) true
	$(PY) -m jetbench analyse open-question --sph-study $(DISORDER) --sph $(DISORDER_RZ16) \
	  --ale-study $(DISORDER_ALE) --ale $(DISORDER_ALE_FINE) \
	  $(foreach f,$(PRINTED_FORMS),--beside "$(f)=$(RUNS)/sph_$(f)") --noise-power --out reports/tangling
	@echo "the verdict is in reports/tangling/; make report builds the reports again with it"

bench: $(STAMP)
	$(PY) -m jetbench.bench

# The same with the r–z SPH's late levels to 90 µs (resolutions 8, 16 and 32; design §9): about
# 4 minutes, about an hour and (estimated) 8 hours on 2 cores.
bench-late: $(STAMP)
	$(PY) -m jetbench.bench --late

clean-runs:
	rm -rf runs

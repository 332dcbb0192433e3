# motionprior: `make install` then `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
export MOTIONPRIOR_DATA ?= $(abspath ../shared/data)
# results of the make targets under this checkout (runs/), not the per-user folder
export MOTIONPRIOR_RUNS ?= $(abspath runs)

.PHONY: install test test-fast lint bench bench-gpu smoke table2 table3 table3-loo table3-source table3-template table3-calibrated splits sweep-kd robustness clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt setuptools  # tests/test_install.py builds the package with it
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev,view]'
	touch $@

test: install
	$(PY) -m pytest -q

test-fast: install
	$(PY) -m pytest -q -m "not slow"

lint: install
	$(VENV)/bin/ruff check motionprior tests bench examples docs
	$(VENV)/bin/ruff format --check motionprior tests bench examples docs

bench: install
	$(PY) -m bench

# FK, EM, batched and streamed reconstruction on a CUDA device beside the CPU, then the CUDA
# correctness tests; both say "no CUDA device" and skip where there is none.
bench-gpu: install
	$(PY) -m bench gpu
	$(PY) -m pytest -q -m cuda

# The paper's evaluation. Both tables come from one sweep (runs/paper): table2 runs its full18
# jobs, table3 all of them (full18 for the ratio); finished jobs are skipped on a rerun.
# Each target is ONE Hydra multirun whose jobs run in parallel on Hydra's launcher:
#   LAUNCHER=joblib (default): JOBS processes on this machine, one torch thread each;
#   LAUNCHER=submitit_slurm: one Slurm job per sweep point (conf/hydra/launcher/*.yaml;
#     set partition/account with LAUNCHER_ARGS="hydra.launcher.partition=cpu ...");
#   LAUNCHER=submitit_local: the submitit code path on this machine, JOBS at a time.
# Jobs that need the same prior share it (the prior cache fits it once, under a lock file).
# A sweep's log goes to runs/<sweep>.log.
LAUNCHER ?= joblib
JOBS ?= 2
ifeq ($(LAUNCHER),joblib)
LAUNCH := hydra/launcher=joblib hydra.launcher.n_jobs=$(JOBS)
else ifeq ($(LAUNCHER),submitit_local)
# submitit's local executor starts every job it is given at once: JOBS at a time
LAUNCH := hydra/launcher=submitit_local hydra.sweeper.max_batch_size=$(JOBS)
else
LAUNCH := hydra/launcher=$(LAUNCHER)
endif
LAUNCHER_ARGS ?=
# SEEDS=N: each cell is fitted with the EM seeds 0..N-1 (++prior.seed, one job per seed) and
# motionprior-tables prints their mean ± sample std; SEEDS=1 (default): one seed, as before.
SEEDS ?= 1
SEED_ARG := $(if $(filter 1,$(SEEDS)),,++prior.seed=$(shell seq -s, 0 $$(($(SEEDS) - 1))))
PAPER := OMP_NUM_THREADS=1 $(VENV)/bin/motionprior-eval experiment=paper eval.progress=false $(LAUNCH) $(SEED_ARG) $(LAUNCHER_ARGS)

table2: install
	@mkdir -p runs
	$(PAPER) markerset=full18 > runs/paper-full18.log 2>&1
	$(VENV)/bin/motionprior-tables runs/paper --table 2

table3: install
	@mkdir -p runs
	$(PAPER) > runs/paper.log 2>&1
	$(VENV)/bin/motionprior-tables runs/paper --table 3

# The self-database half with the paper's leave-one-out folds (self-db fits are small).
table3-loo: install
	@mkdir -p runs
	$(PAPER) data.db=self eval.folds=loo hydra.sweep.dir=runs/paper_loo > runs/paper-loo.log 2>&1
	$(VENV)/bin/motionprior-tables runs/paper_loo --table 3

# The paper's four constraints and plain IK (the extra diag / full rows are left to table3).
PAPER4 := prior=fa,ppca,ksubspaces,isotropic,none

# Stricter: hold out whole sources (capture setups; eval.group=source), one fold per source
# group. A category of one source has no self database: its cells print n/a.
table3-source: install
	@mkdir -p runs
	$(PAPER) $(PAPER4) markerset=sparse6 eval.group=source eval.folds=loo hydra.sweep.dir=runs/paper_source > runs/paper_source.log 2>&1
	$(VENV)/bin/motionprior-tables runs/paper_source --table 3-only

# No oracle skeleton: the solver gets a template body scaled to the markers (same priors as table3).
table3-template: install
	@mkdir -p runs
	$(PAPER) $(PAPER4) markerset=sparse6 eval.skeleton=template hydra.sweep.dir=runs/paper_template > runs/paper_template.log 2>&1
	$(VENV)/bin/motionprior-tables runs/paper_template --table 3-only

# No oracle skeleton, trackers strapped 4 cm / 20 deg off their joints (unknown to the solver),
# 5 mm / 2 deg noise and 5% gaps in 10-frame bursts: body and mountings calibrated on each
# clip's first 2 s and a T-pose frame (motionprior.evaluation.calibrated).
table3-calibrated: install
	@mkdir -p runs
	$(PAPER) $(PAPER4) markerset=sparse6 eval.skeleton=calibrated eval.mount_cm=4 eval.mount_deg=20 eval.noise_cm=0.5 eval.noise_deg=2 eval.dropout=0.05 eval.burst_frames=10 hydra.sweep.dir=runs/paper_calibrated > runs/paper_calibrated.log 2>&1
	$(VENV)/bin/motionprior-tables runs/paper_calibrated --table 3-only

# Every job's splits.json for the paper grid, nothing loaded or fitted (seconds).
splits: install
	$(PAPER) eval.dry_run=true hydra.sweep.dir=runs/paper_splits

# Same pipeline, small subset (CI), through the same launcher.
smoke: install
	OMP_NUM_THREADS=1 $(VENV)/bin/motionprior-eval experiment=smoke eval.progress=false $(LAUNCH) $(LAUNCHER_ARGS)
	$(VENV)/bin/motionprior-tables runs/smoke --table 3

# Error against K and d: the low-rank priors over K x d, isotropic (no d) over K alone.
sweep-kd: install
	$(VENV)/bin/motionprior-eval experiment=sweep_kd eval.progress=false
	$(VENV)/bin/motionprior-eval experiment=sweep_kd eval.progress=false prior=isotropic prior.latent_dim=0
	$(VENV)/bin/motionprior-plot-kd runs/sweep_kd

# Error against marker noise and occlusion, per prior: noise with every sample present, then
# occlusion without noise (conf/experiment/robustness.yaml).
robustness: install
	$(VENV)/bin/motionprior-eval experiment=robustness eval.progress=false
	$(VENV)/bin/motionprior-eval experiment=robustness eval.progress=false +noise=0 eval.dropout=0.2,0.4
	$(VENV)/bin/motionprior-tables runs/robustness --robustness

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

# ugm: every target sets itself up first, so a fresh clone needs nothing typed beforehand.
#   make train CATEGORY=tops [ARGS='experiment=smoke ...']
#   make test
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
CATEGORY ?= tops
ARGS ?=
STAMP := $(VENV)/.ugm-setup

.PHONY: setup test test-all lint format train garments clean bench-garments bench-sim

setup: $(STAMP)

# Without a GPU, take the CPU build of torch first, so pip never fetches a multi-GB CUDA one.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	if ! command -v nvidia-smi >/dev/null 2>&1; then $(BIN)/pip install 'torch==2.13.*'; fi
	$(BIN)/pip install -e '.[test,usd]'
	touch $(STAMP)

test: setup  ## the fast tier (what CI runs)
	$(BIN)/python -m pytest

test-all: setup  ## every test, the slow ones too
	$(BIN)/python -m pytest -m ''

lint: setup
	$(BIN)/ruff check src tests plugins
	$(BIN)/ruff format --check src tests plugins

format: setup
	$(BIN)/ruff check --fix src tests plugins
	$(BIN)/ruff format src tests plugins

# The profile follows the machine (a GPU: the paper's scale; none: the 2-core CPU profile),
# unless ARGS names an experiment itself.
PROFILE ?= $(if $(shell command -v nvidia-smi 2>/dev/null),paper,cpu)
train: setup
	$(BIN)/ugm-train category=$(CATEGORY) $(if $(findstring experiment=,$(ARGS)),,experiment=$(PROFILE)) $(ARGS)

# The ablation table (Table 4's correspondence side): the full method and w/o CD, CO, C2F, one
# training each on the same data (Hydra multirun), then the tables with the paper's ordering
# checked (w/o CD worst). UGM_ROOT moves outputs/ as for train.
.PHONY: ablations
ABLATIONS_DIR ?= $(or $(UGM_ROOT),.)/outputs/ablations/$(CATEGORY)
ablations: setup  ## full vs w/o CD / CO / C2F for CATEGORY, then $(ABLATIONS_DIR)/tables.md
	$(BIN)/ugm-train -m category=$(CATEGORY) $(if $(findstring experiment=,$(ARGS)),,experiment=$(PROFILE)) ablation=full,wo_cd,wo_co,wo_c2f hydra.sweep.dir=$(ABLATIONS_DIR) $(ARGS)
	$(BIN)/ugm-report --runs $(ABLATIONS_DIR) --out $(ABLATIONS_DIR)/tables.md
	@cat $(ABLATIONS_DIR)/tables.md

.PHONY: evaluate
evaluate: setup  ## a policy on a task, e.g. ARGS='task=unfold policy=oracle init=DROP'
	$(BIN)/ugm-evaluate category=$(CATEGORY) $(ARGS)

garments: setup  ## a picture of 16 garments of CATEGORY
	$(BIN)/ugm-garments --category $(CATEGORY) -n 16 --out outputs/garments-$(CATEGORY).png

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

bench-garments: setup  ## ms per procedural garment, per category and resolution
	$(BIN)/python -m ugm.garments.bench

bench-sim: setup  ## simulator speed and per-kernel time on this machine's device (GPU if there is one), ARGS='--worlds 1 64 --out f.json'
	$(BIN)/python -m ugm.sim.bench $(ARGS)

.PHONY: audit-sim
audit-sim: setup  ## physics kept honest: layer order, pinned flings, divergence after crumples, flings and drops, ARGS='--worlds 100'
	$(BIN)/python -m ugm.sim.audit $(ARGS)

.PHONY: bench-selfplay
bench-selfplay: setup  ## self-play samples/s, recycling worlds against lockstep, ARGS='--worlds 64 --states 3'
	$(BIN)/python -m ugm.data.bench $(ARGS)

.PHONY: tables
RUNS ?= outputs
OUT ?= outputs/tables.md
tables: setup  ## Markdown tables like the paper's Tables 1-4 from the offline wandb runs under RUNS
	$(BIN)/ugm-report --runs $(RUNS) --out $(OUT)

.PHONY: bench-train
bench-train: setup  ## correspondence-network training step, sampling and query latency (GPU if there is one)
	$(BIN)/python -m ugm.models.bench

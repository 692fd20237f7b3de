# hidio-jax. Every target builds the venv it needs (.venv, from pyproject.toml's pins) on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)
# MJX on the CPU needs XLA's fusion emitters off (the 7-DoF arm ran ~1000x slower with them); harmless on a GPU.
export XLA_FLAGS ?= --xla_cpu_use_fusion_emitters=false
export PYTHONUNBUFFERED := 1

ENV ?= kick_ball
ALGO ?= hidio
STEPS ?=
SEED ?= 0
FRAMES ?= 60
OUT ?=

.PHONY: venv test lint train render bench-envs agreement clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	rm -f $(VENV)/.installed-*; touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check envs_mjx hidio_jax experiments tests

test: lint
	$(BIN)/python -m pytest -q -rs

# The trainer lands with the SAC loop (issue #3) and the HIDIO agent (issue #4); until then this says so.
train: $(STAMP)
	@if [ -f hidio_jax/train.py ]; then \
	  $(BIN)/python -m hidio_jax.train --env $(ENV) --algo $(ALGO) --seed $(SEED) $(if $(STEPS),--steps $(STEPS)); \
	else \
	  echo "make train: the trainer is not built yet (issues #3 SAC loop, #4 HIDIO agent)." >&2; \
	  echo "What runs today: make render ENV=$(ENV), make bench-envs, make agreement, make test." >&2; exit 2; \
	fi

render: $(STAMP)
	$(BIN)/python -m envs_mjx.render --env $(ENV) --frames $(FRAMES) --seed $(SEED) $(if $(OUT),--out $(OUT))

bench-envs: $(STAMP)
	$(BIN)/python -m experiments.bench.envs

agreement: $(STAMP)
	$(BIN)/python -m experiments.bench.physics_agreement

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

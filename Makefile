# hidio-jax. Every target builds the venv it needs (.venv, from pyproject.toml's pins) on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)
# MJX on the CPU needs XLA's fusion emitters off (the 7-DoF arm ran ~1000x slower with them); harmless on a GPU.
export XLA_FLAGS ?= --xla_cpu_use_fusion_emitters=false
export PYTHONUNBUFFERED := 1

# Empty means the trainer's default (kick_ball, hidio, seed 0), or, with RESUME, the run's own value.
ENV ?=
ALGO ?=
STEPS ?=
SEED ?=
RESUME ?=
RUN ?=
FEATURE ?=
K ?=
SHORTSIGHTED ?=
NUM_ENVS ?=
SCALE ?=
DEVICES ?=
ARGS ?=
CKPT ?=
FEATURES ?=
SEEDS ?=
EPISODES ?= 100
FRAMES ?= 60
OUT ?=
TIME_LIMIT ?=
TEST_WORKERS ?= 2

.PHONY: venv test lint train eval sweep reproduce bench-sweep bench-learner bench-loop bench-profile render bench-envs agreement fidelity clean

# uv installs the same pins as pip, bytecode compiled as pip does, in a third of the time (14 s against 46 s on 2
# cores); pip is the fallback where uv cannot be had.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	{ $(BIN)/pip install -q uv==0.13.15 && $(BIN)/uv pip install -q --compile-bytecode --python $(BIN)/python -e '.[dev]'; } \
	  || { $(BIN)/pip install -q --upgrade pip && $(BIN)/pip install -q -e '.[dev]'; }
	rm -f $(VENV)/.installed-*; touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check envs_mjx hidio_jax experiments tests

# Two workers, whole modules each (a module's compiled fixtures stay in one process), longest first
# (tests/conftest.py): most of the suite is single-threaded XLA compiles, which leave a second core idle.
# TEST_WORKERS=0 runs it in one process. -rfEs and COLUMNS: the short summary ends the output with each failure's
# reason whole, which is what a CI log's tail shows; above it, the 15 slowest tests (where the time goes).
test: lint
	COLUMNS=200 $(BIN)/python -m pytest -q -rfEs -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder --durations=15

# make train ENV=kickball [ALGO=hidio|sac|sac_actrepeat|hiro|hippo] [STEPS=] [SEED=] [RUN=] [FEATURE=] [K=] [SHORTSIGHTED=]
#            [SCALE=paper|one_gpu] [NUM_ENVS=] [DEVICES=] [ARGS="--set sac.batch_size=512 ..."]
#            make train RESUME=<run dir> [STEPS=]
train: $(STAMP)
	$(BIN)/python -m hidio_jax.train $(if $(ENV),--env $(ENV)) $(if $(ALGO),--algo $(ALGO)) \
	  $(if $(SEED),--seed $(SEED)) $(if $(STEPS),--steps $(STEPS)) $(if $(RESUME),--resume $(RESUME)) \
	  $(if $(RUN),--run $(RUN)) $(if $(FEATURE),--feature $(FEATURE)) $(if $(K),--k $(K)) \
	  $(if $(SHORTSIGHTED),--shortsighted $(SHORTSIGHTED)) $(if $(NUM_ENVS),--num-envs $(NUM_ENVS)) \
	  $(if $(SCALE),--scale $(SCALE)) $(if $(DEVICES),--devices $(DEVICES)) $(ARGS)

# make eval CKPT=<run dir or step dir> [EPISODES=100] [SEED=0]
eval: $(STAMP)
	@test -n "$(CKPT)" || { echo "make eval: set CKPT=<run dir or checkpoint step dir>" >&2; exit 2; }
	$(BIN)/python -m hidio_jax.eval_checkpoint --ckpt $(CKPT) --episodes $(EPISODES) --seed $(or $(SEED),0)

# make sweep ENV=pusher FEATURES=state,action,state_diff,state_action,state_concat,action_concat K=1,3,5 SEEDS=3 \
#            STEPS=300000 [SHORTSIGHTED=hard,soft] [PRETRAIN=0,1/16,1/8,1/4: fractions of STEPS, the paper's
#            pre-training baseline] [OUT=runs/sweep_x] [DEVICES=n: the runs spread over n devices]
#            [ARGS="--set loop.num_envs=16 ..."]
sweep: $(STAMP)
	@test -n "$(STEPS)" || { echo "make sweep: set STEPS=<env steps per run>" >&2; exit 2; }
	$(BIN)/python -m experiments.sweep --env $(or $(ENV),pusher) --steps $(STEPS) $(if $(FEATURES),--features $(FEATURES)) \
	  $(if $(K),--k $(K)) $(if $(SEEDS),--seeds $(SEEDS)) $(if $(SHORTSIGHTED),--shortsighted $(SHORTSIGHTED)) \
	  $(if $(PRETRAIN),--pretrain $(PRETRAIN)) \
	  $(if $(SEED),--seed-base $(SEED)) $(if $(OUT),--out $(OUT)) $(if $(DEVICES),--devices $(DEVICES)) $(ARGS)

# make reproduce ENV=pusher [SEEDS=3] [TIME_LIMIT=540] [ARGS="--methods hidio_state_action,sac"]: the paper's runs
# of one task, resumable (a call stops checkpointed at TIME_LIMIT seconds; the next goes on); experiments/reproduce
reproduce: $(STAMP)
	$(BIN)/python -m experiments.reproduce --task $(or $(ENV),pusher) $(if $(SEEDS),--seeds $(SEEDS)) \
	  $(if $(TIME_LIMIT),--time-limit $(TIME_LIMIT)) $(if $(OUT),--out $(OUT)) $(if $(DEVICES),--devices $(DEVICES)) \
	  $(ARGS)

bench-learner: $(STAMP)
	$(BIN)/python -m experiments.bench.learner

# make bench-loop [ENV=pusher] [ARGS="--ratios 1,8,64 --brax --raw"]: the training loop's env steps/s, its time
# split, compile time and memory (issue #7); on the GPU machine see scripts/gpu/gpu_flags.sh
bench-loop: $(STAMP)
	$(BIN)/python -m experiments.bench.loop --task $(or $(ENV),pusher) $(ARGS)

# make bench-profile [ENV=pusher] [ARGS="--what learner,loop,brax --ratio 64"]: where a step's device time goes,
# kernel by kernel, ours beside brax's (experiments/bench/profile.py)
bench-profile: $(STAMP)
	$(BIN)/python -m experiments.bench.profile --task $(or $(ENV),pusher) $(ARGS)

bench-sweep: $(STAMP)
	$(BIN)/python -m experiments.bench.sweep_cpu

render: $(STAMP)
	$(BIN)/python -m envs_mjx.render --env $(or $(ENV),kick_ball) --frames $(FRAMES) --seed $(or $(SEED),0) $(if $(OUT),--out $(OUT))

bench-envs: $(STAMP)
	$(BIN)/python -m experiments.bench.envs

agreement: $(STAMP)
	$(BIN)/python -m experiments.bench.physics_agreement

# Our tasks against the models the authors' code ran (docs/fidelity.md): one table per task, with its bounds.
fidelity: $(STAMP)
	$(BIN)/python -m experiments.fidelity

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

# The first GPU command of a session after CPU-only changes: checks them under the GPU image's jax in one call.
#   export HIDIO_JAX_COMMIT=<commit>; source scripts/gpu/device_prelude.sh && bash scripts/gpu/gpu_smoke.sh
# 1. versions, devices and orbax's multihost barrier; 2. a Reacher SAC run and its resume (the resume must compile
# nothing the run did not: its compile lines are counted); 3. the GoalTask loop at 128 x 25 against 32 x 100 with
# brax's SAC and the raw env (issue #7); 4. the Pusher loop at 2048 envs, replay ratios 1 and 64, against brax's.
# Between 2 and 3: the bare learner, ours against brax's SGD step (experiments/bench/learner.py --algos sac,brax).
# Results and logs land in $OUT. BUDGET_S: seconds the whole command may take (default 580). REPLAY: the Pusher loop's
# replay size (default the bench's 2^19; our Pusher config's own 4000000 shows brax's full-buffer roll at full size).
set -o pipefail
: "${OUT:?set OUT}" "${BUDGET_S:=580}" "${PY:=python3}"
quiet() { grep -v -e '^Failed to import' -e '^ '; }
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
$PY -c "import jax, flax, optax, mujoco; from orbax.checkpoint.multihost import get_barrier_sync_fn
print('jax', jax.__version__, 'flax', flax.__version__, 'optax', optax.__version__, 'mujoco', mujoco.__version__, jax.devices())" 2>&1 | tail -1
S=$SECONDS
$PY -m hidio_jax.train --env reacher --algo sac --steps 20000 --run runs/smoke --set loop.eval_every=20000 \
  --set loop.checkpoint_every=20000 --no-progress > "$OUT/smoke_train.log" 2>&1
echo "train: rc $? in $((SECONDS - S))s"; tail -n 2 "$OUT/smoke_train.log"
S=$SECONDS
JAX_LOG_COMPILES=1 $PY -m hidio_jax.train --resume runs/smoke --steps 40000 --no-progress > "$OUT/smoke_resume.log" 2>&1
echo "resume: rc $? in $((SECONDS - S))s, $(grep -c -i 'compiling' "$OUT/smoke_resume.log") compile lines"
tail -n 1 runs/smoke/metrics.jsonl | cut -c1-200
cp runs/smoke/config.json "$OUT/smoke_config.json"
left() { echo $((BUDGET_S - SECONDS - 10)); }
# the bare learners side by side (issue #3): our SAC update against brax's own SGD step, same shapes and batch
t=$(left); [ "$t" -gt 90 ] && t=90
[ "$t" -gt 40 ] && OUT="$OUT/learner" timeout "$t" $PY -m experiments.bench.learner --task pusher --algos sac,brax \
  --batches 2048 --set sac.hidden=256,256 2>&1 | quiet | tail -n 4
t=$(left); [ "$t" -gt 210 ] && t=210
[ "$t" -gt 60 ] && timeout "$t" $PY -m experiments.bench.loop --task goal_task --algos sac,hidio --num-envs 128,32 --batch 1024 \
  --ratios 32 --no-split --raw --brax --seconds 3 2>&1 | quiet | tail -n 14
t=$(left)
[ "$t" -gt 60 ] && timeout "$t" $PY -m experiments.bench.loop --task pusher --algos sac,hidio --num-envs 2048 \
  --batch 2048 --ratios 1,64 --replay "${REPLAY:-524288}" --raw --brax --seconds 3 2>&1 | quiet | tail -n 14
ls "$OUT"

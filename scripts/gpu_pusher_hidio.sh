# The Pusher HIDIO run behind issues #4 and #5 (learning curve, checkpoint eval, option picture), for one GPU
# command: source scripts/device_prelude.sh && bash scripts/gpu_pusher_hidio.sh. Writes at most 8 files under $OUT
# (the device's limit): the run dir's metrics, curve and a tarball of the whole run (config, checkpoints, events).
# STEPS, NUM_ENVS and TRAIN_S (a wall-clock cap; checkpoints every 500k steps keep what was reached) may be set.
set -o pipefail
: "${OUT:?set OUT}" "${STEPS:=3e6}" "${NUM_ENVS:=256}" "${TRAIN_S:=420}" "${PY:=python3}"
RUN=/tmp/pusher_hidio
rm -rf "$RUN"
timeout "$TRAIN_S" $PY -m hidio_jax.train --env pusher --algo hidio --steps "$STEPS" --num-envs "$NUM_ENVS" \
  --run "$RUN" --no-progress --set loop.log_every=100000 --set loop.eval_every=500000 \
  --set loop.checkpoint_every=500000 --set loop.checkpoint_replay_max_mb=0 "$@" 2>&1 | tee "$OUT/train.log"
echo "train exit: $?"
$PY -m hidio_jax.eval_checkpoint --ckpt "$RUN" --episodes 200 --out "$OUT/eval.json"
$PY -m experiments.option_pictures --ckpt "$RUN" --out "$OUT/options_pusher.png"
cp "$RUN/metrics.jsonl" "$RUN/curve.png" "$OUT/" 2>/dev/null
tar czf "$OUT/pusher_hidio_run.tgz" -C /tmp pusher_hidio
ls -la "$OUT"

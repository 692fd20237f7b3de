# XLA GPU flags against compile time and speed (issue #7): the raw env step and the bare learner under each flag
# set, each in its own process (XLA reads its flags once); then, with the time left, `experiments.bench.loop`.
#   source scripts/device_prelude.sh && bash scripts/gpu_flags.sh [loop bench flags]
# BUDGET_S: seconds the whole command may take (default 560); FLAG_SETS (default "prelude graphs xla_default");
# FUSED=0 skips the fused update's learner run, ENVS=0 the env step's; no loop bench flags: no loop bench.
# Everything lands in $OUT/perf.tgz. A short one (machines here are often taken back mid-call, and a call taken
# back returns nothing): FLAG_SETS="prelude graphs" FUSED=0 ENVS=0 BUDGET_S=240 ... --ratios 8 --mesh 8 --no-split
set -o pipefail
: "${OUT:?set OUT}" "${BUDGET_S:=560}" "${TASK:=pusher}" "${PY:=python3}"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
base="$XLA_FLAGS"
graphs="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL"
declare -A SETS=([prelude]="$base" [graphs]="$base $graphs --xla_gpu_graph_min_graph_size=1" [xla_default]="")
for name in ${FLAG_SETS:-prelude graphs xla_default}; do
  echo "== flags $name: ${SETS[$name]}"
  [ "${ENVS:-1}" = 1 ] && XLA_FLAGS="${SETS[$name]}" OUT="$OUT/res/flags_$name" timeout 110 \
    $PY -m experiments.bench.envs --tasks "$TASK" --batches 2048 2>&1 | grep -E "batch +2048:"
  XLA_FLAGS="${SETS[$name]}" OUT="$OUT/res/flags_$name" timeout 110 $PY -m experiments.bench.learner --task "$TASK" \
    --batches 2048 2>&1 | grep -E "batch +2048:"
done
if [ "${FUSED:-1}" = 1 ]; then
  echo "== fused update, prelude flags"
  OUT="$OUT/res/fused" timeout 100 $PY -m experiments.bench.learner --task "$TASK" --batches 2048 \
    --set sac.fused_update=true 2>&1 | grep -E "batch +2048:"
fi
left=$((BUDGET_S - SECONDS - 20))
echo "== loop bench for at most ${left}s: $*"
[ "$#" -gt 0 ] && [ "$left" -gt 60 ] && OUT="$OUT/res" timeout "$left" $PY -m experiments.bench.loop --task "$TASK" "$@" 2>&1 \
  | grep -v -e '^Failed to import' -e '^ ' | tail -n 30
tar czf "$OUT/perf.tgz" -C "$OUT" res

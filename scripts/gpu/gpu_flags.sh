# One GPU command for the XLA flag figures of docs/performance.md: `experiments.bench.loop` (if given flags), then the raw env step and the
# bare learner under each XLA flag set, each in its own process (XLA reads its flags once), while time is left.
#   source scripts/gpu/device_prelude.sh && bash scripts/gpu/gpu_flags.sh [loop bench flags]
# BUDGET_S: seconds the whole command may take (default 560); LOOP_S: the loop bench's share (default half);
# FLAG_SETS (default "prelude graphs xla_default"; also graphs_body); ENVS=0 skips the env step; VARIANTS
# (default "no_presample"): the learner with loop.presample off (the prelude's flags).
# Everything lands in $OUT/perf.tgz. A short one (machines here are often taken back mid-call, and a call taken
# back returns nothing): BUDGET_S=220 LOOP_S=130 FLAG_SETS="prelude graphs" ENVS=0 VARIANTS= ... --ratios 8 --mesh 8
set -o pipefail
: "${OUT:?set OUT}" "${BUDGET_S:=560}" "${TASK:=pusher}" "${PY:=python3}"
: "${LOOP_S:=$((BUDGET_S / 2))}"
mkdir -p "$OUT/res"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
left() { echo $((BUDGET_S - SECONDS - 15)); }
if [ "$#" -gt 0 ]; then
  echo "== loop bench for at most ${LOOP_S}s: $*"
  OUT="$OUT/res" timeout "$LOOP_S" $PY -m experiments.bench.loop --task "$TASK" "$@" 2>&1 \
    | grep -v -e '^Failed to import' -e '^ ' | tail -n 30
fi
base="$XLA_FLAGS"
graphs="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL"
# graphs_body: the loop bodies' kernels as graphs, the loops themselves left to the host (graphs with WHILE in them
# made the learner slower).
body="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN"
declare -A SETS=([prelude]="$base" [graphs]="$base $graphs --xla_gpu_graph_min_graph_size=1"
                 [graphs_body]="$base $body --xla_gpu_graph_min_graph_size=1" [xla_default]="")
runs=()
for name in ${FLAG_SETS:-prelude graphs xla_default}; do
  [ "${ENVS:-1}" = 1 ] && runs+=("$name envs")
  runs+=("$name learner")
done
for v in ${VARIANTS-no_presample}; do runs+=("prelude $v"); done
for r in "${runs[@]}"; do
  set -- $r
  t=$(left); [ "$t" -gt 30 ] || { echo "== no time left for: $r"; continue; }
  [ "$t" -gt 110 ] && t=110
  echo "== $r (flags ${SETS[$1]:-none})"
  case $2 in
    envs) XLA_FLAGS="${SETS[$1]}" OUT="$OUT/res/flags_$1" timeout "$t" $PY -m experiments.bench.envs --tasks "$TASK" \
            --batches 2048 2>&1 | grep -E "batch +2048:" ;;
    learner) XLA_FLAGS="${SETS[$1]}" OUT="$OUT/res/flags_$1" timeout "$t" $PY -m experiments.bench.learner \
               --task "$TASK" --batches 2048 2>&1 | grep -E "batch +2048:" ;;
    no_presample)
      OUT="$OUT/res/$2" timeout "$t" $PY -m experiments.bench.learner --task "$TASK" --batches 2048 \
        --set loop.presample=false 2>&1 | grep -E "batch +2048:" ;;
    *) echo "gpu_flags: unknown variant '$2'; valid: no_presample" >&2 ;;
  esac
done
tar czf "$OUT/perf.tgz" -C "$OUT" res

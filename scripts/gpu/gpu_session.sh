# One GPU command for the paper's runs of one task (issue #8), resumable: on a warm machine the next call goes on
# from runs/. (The learner and loop benchmarks are scripts/gpu/gpu_flags.sh.)
#   source scripts/gpu/device_prelude.sh && bash scripts/gpu/gpu_session.sh [reproduce flags, e.g. --methods sac]
# BUDGET_S: the seconds the whole command may take (default 570); TASK (default pusher); MARGIN_S: seconds kept
# back after the reproduction's time limit (default 120); NAME: the run directory under runs/ and the name of what
# comes back under $OUT (default reproduce_$TASK), so that several sessions can share one GPU, each in the
# background with its own NAME and XLA_PYTHON_CLIENT_MEM_FRACTION. Three files come back per NAME (at most 8
# do): its log, the card's load (gpu.csv) and a tarball of runs/$NAME without checkpoints (the runs, curves and
# the reproduction table).
# Sharing buys no throughput for groups as large as the one-GPU scale's (two KickBall HIDIO groups of 3 runs on
# one H100: 3.4-3.7K env steps/s per run each, 7.4-8.2K alone; docs/performance.md): it only lets two
# groups move at once, and both compile at the same time. Run them in turn where the GPU time allows.
set -o pipefail
: "${OUT:?set OUT}" "${MARGIN_S:=120}" "${BUDGET_S:=570}" "${TASK:=pusher}" "${PY:=python3}" "${NAME:=reproduce_$TASK}"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
# Kept back for what follows the time limit: the stop's checkpoint (it holds the group's replay, about 10 GB for
# 9 Pusher HIDIO runs), the summary, the tarball and the copy back. MARGIN_S (default 120). The reproduction's
# --time-limit counts from its own process's start, so its imports come out of `left`, not out of the margin.
if [ "$MARGIN_S" -lt 30 ]; then
  echo "MARGIN_S=${MARGIN_S} is too small: the stop's checkpoint and the watchdog (20 s) need >= 30 s" >&2; exit 2
fi
# GRACE_S of the margin: a group at its time limit that can end within it goes on to its end rather than leave a
# few chunks to the next command (--finish-grace, hidio_jax/loop.py TimeLimit). By default what the margin holds
# beyond those 30 s, at most 15 (once a GoalTask group stopped 8K env steps short of its 5M, and its
# machine was taken back before the next command).
: "${GRACE_S:=$(( MARGIN_S - 30 < 15 ? MARGIN_S - 30 : 15 ))}"
if [ "$GRACE_S" -lt 0 ] || [ $((MARGIN_S - GRACE_S)) -lt 30 ]; then
  echo "GRACE_S=${GRACE_S} must be >= 0 and leave 30 s of MARGIN_S=${MARGIN_S} (the watchdog's 20 s and the" \
    "checkpoint's)" >&2; exit 2
fi
left=$((BUDGET_S - SECONDS - MARGIN_S))
# A run that stalls past its time limit (a chunk that never returns) would take the log with it when the device
# kills the command: the watchdog sends SIGABRT 20 s before the budget ends, and faulthandler writes every
# thread's stack into the log, which comes back with the tarball. The filter drops the config's JSON dump.
watchdog=$((left + MARGIN_S - 20))
echo "reproduce for at most ${left}s, ${GRACE_S}s more to finish a group (stacks dumped at ${watchdog}s if it is still running)"
mkdir -p "$OUT/$NAME"
# The card's load every 30 s beside it (gpu.csv): a stall with the GPU at 100% is a kernel, at 0% the host.
nvidia-smi --query-gpu=timestamp,utilization.gpu,memory.used --format=csv -l 30 >"$OUT/$NAME/gpu.csv" 2>/dev/null &
smi=$!
timeout -s ABRT -k 10 "$watchdog" \
  $PY -X faulthandler -m experiments.reproduce --task "$TASK" --out "runs/$NAME" --results "runs/$NAME" \
  --time-limit "$left" --finish-grace "$GRACE_S" "$@" 2>&1 \
  | awk '/^  File |^Thread |^Current thread |^Fatal Python/ {print; fflush(); next}
         /^Failed to import|^ "|^  |^ }|^[{}]/ {next} {print; fflush()}' \
  | tee "$OUT/$NAME/reproduce.log" | tail -n 60
kill "$smi" 2>/dev/null
# Stuck or only slow? After the watchdog's abort, each run's last logged chunk says: one logged seconds before is
# a slow run (with command buffers off, 3x slower, one looked like a stall), minutes before a stuck one.
# An abort after the driver's last line (experiments/reproduce/driver.py DONE_LINE) came while jax tore its backends
# down at exit (20 s were once not enough after a KickBall HIDIO group's stop): nothing was lost.
if ! grep -q "^Fatal Python error: Aborted" "$OUT/$NAME/reproduce.log"; then
  :
elif grep -q "^reproduce: all written" "$OUT/$NAME/reproduce.log"; then
  echo "after the abort: it came at exit, after the reproduction had closed its checkpoints and written its" \
    "table; nothing was lost (a larger MARGIN_S leaves the exit more time)" | tee -a "$OUT/$NAME/reproduce.log"
else
  $PY - "runs/$NAME" <<'PYEOF' 2>&1 | tee -a "$OUT/$NAME/reproduce.log"
import glob, json, os, sys, time
for path in sorted(glob.glob(os.path.join(sys.argv[1], "*", "runs", "*", "metrics.jsonl"))):
    lines = [line for line in open(path) if line.strip()]
    run = os.path.basename(os.path.dirname(path))
    if not lines:
        print(f"after the abort: {run} logged no chunk")
        continue
    try:
        last = json.loads(lines[-1])
    except json.JSONDecodeError:
        print(f"after the abort: {run}'s last line is cut short")
        continue
    print(f"after the abort: {run} logged its last chunk {time.time() - os.path.getmtime(path):.0f}s before this "
          f"line, at {last['env_steps']} env steps, {last['wall_s']:.0f}s into its command, "
          f"{last['env_steps_per_s']:,.0f} env steps/s")
PYEOF
fi
# The group's every run reached its budget and its table is written: scripts/gpu/gpu_queue.sh skips it from now on.
if grep -q "^reproduce: all written" "$OUT/$NAME/reproduce.log" && ! grep -q "^unfinished" "$OUT/$NAME/reproduce.log"; then
  touch "runs/$NAME/DONE"
fi
tar czf "$OUT/$NAME/$NAME.tgz" --exclude=checkpoints -C runs "$NAME"
ls -la "$OUT/$NAME"

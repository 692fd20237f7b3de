# One GPU command for the paper's runs of one task (issue #8), resumable: on a warm machine the next call goes on
# from runs/. (The learner and loop benchmarks are scripts/gpu_flags.sh.)
#   source scripts/device_prelude.sh && bash scripts/gpu_session.sh [reproduce flags, e.g. --methods sac --seeds 1]
# BUDGET_S: the seconds the whole command may take (default 570); TASK (default pusher); MARGIN_S: seconds kept
# back after the reproduction's time limit (default 120).
set -o pipefail
: "${OUT:?set OUT}" "${BUDGET_S:=570}" "${TASK:=pusher}" "${PY:=python3}"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
# Kept back for what follows the time limit: the stop's checkpoint (it holds the group's replay, about 10 GB for
# 9 Pusher HIDIO runs), the summary, the tarball and the copy back. MARGIN_S (default 120).
left=$((BUDGET_S - SECONDS - ${MARGIN_S:-120}))
echo "reproduce for at most ${left}s"
$PY -m experiments.reproduce --task "$TASK" --out "runs/reproduce_$TASK" --results "$OUT" --time-limit "$left" "$@" \
  2>&1 | grep -v -e '^Failed to import' -e '^ "' -e '^  ' -e '^ }' -e '^{' -e '^}' | tee "$OUT/reproduce.log" | tail -n 40
cp "runs/reproduce_$TASK/curves.png" "runs/reproduce_$TASK/curves.json" "$OUT/" 2>/dev/null
tar czf "$OUT/reproduce_$TASK.tgz" --exclude=checkpoints -C runs "reproduce_$TASK"
ls -la "$OUT"

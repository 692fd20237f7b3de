# The GPU queue of issue #8 as one command line, repeated on a warm machine until it reports the queue done: the
# groups of QUEUE in order, each through gpu_session.sh with what is left of this command's BUDGET_S. A finished
# group (its runs/NAME/DONE) is skipped, an unfinished one resumes from its checkpoints (on a fresh machine from the
# resume pack in .resume/ that the last command sent back), and the queue stops at the first group this command
# does not finish (its time ran out, or it failed: its log says which).
#   source scripts/gpu/device_prelude.sh && \
#   QUEUE="goal_task:gt_state_diff:hidio_state_diff kick_ball:kb_action:hidio_action" bash scripts/gpu/gpu_queue.sh
# QUEUE: space-separated task:name:methods (methods comma-separated, as --methods takes them). BUDGET_S (default
# 588): the seconds the whole command may take. MARGIN_S (default 45) goes to each group. MIN_START_S (default
# 300): a group not yet started starts only with this much left, enough for its first chunk (the compile and the
# first evaluation: 57-160 s on a GPU) and its time limit's checkpoint; a started group (its runs/ here, or its pack
# in .resume/) resumes with MARGIN_S + 60.
# Arguments after the script go to every group's reproduction (e.g. --seeds 1).
set -o pipefail
: "${OUT:?set OUT}" "${QUEUE:?set QUEUE (task:name:methods ...)}" "${BUDGET_S:=588}" "${MARGIN_S:=45}"
: "${MIN_START_S:=300}"
here=$(dirname "$0")
for item in $QUEUE; do
  IFS=: read -r task name methods extra <<<"$item"
  if [ -z "$task" ] || [ -z "$name" ] || [ -z "$methods" ] || [ -n "$extra" ]; then
    echo "gpu_queue: bad QUEUE item '$item': want task:name:methods, e.g. goal_task:gt_state_diff:hidio_state_diff" >&2
    exit 2
  fi
done
ran=0
for item in $QUEUE; do
  IFS=: read -r task name methods <<<"$item"
  if [ -e "runs/$name/DONE" ]; then
    echo "gpu_queue: $name finished before, skipped"
    continue
  fi
  # Each group sends 2 files back, the one left unfinished its resume pack too (up to 4 parts of 15 MiB), and at
  # most 8 files come back from a command: a third group waits for the next one.
  if [ "$ran" -ge 2 ]; then
    echo "gpu_queue: two groups ran in this command (with a resume pack, the 8 files that come back); run the queue again for $name"
    exit 0
  fi
  left=$((BUDGET_S - SECONDS))
  need=$MIN_START_S
  # Started: its checkpoints are on this machine, or its resume pack travelled here (a fresh machine).
  if [ -d "runs/$name" ] || compgen -G ".resume/$name.resume.tgz.part-*" >/dev/null; then
    need=$((MARGIN_S + 60))
  fi
  if [ "$left" -lt "$need" ]; then
    echo "gpu_queue: ${left}s left, under the ${need}s that $name needs to start; run the queue again"
    exit 0
  fi
  echo "gpu_queue: $name ($task, $methods) with ${left}s"
  BUDGET_S=$left MARGIN_S=$MARGIN_S TASK=$task NAME=$name bash "$here/gpu_session.sh" --methods "$methods" "$@"
  ran=$((ran + 1))
  if [ ! -e "runs/$name/DONE" ]; then
    echo "gpu_queue: $name not finished in this command (its log above says why); run the queue again to resume it"
    exit 0
  fi
done
echo "gpu_queue: every group of the queue is done"

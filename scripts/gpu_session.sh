# One GPU command for the figures of issues #3-#5 (the device gives few, short calls): SAC vs brax SAC (and the
# HIDIO loop) on Pusher, then a Pusher HIDIO run with what time is left (scripts/gpu_pusher_hidio.sh).
#   source scripts/device_prelude.sh && bash scripts/gpu_session.sh
# BUDGET_S: the seconds the whole command may take (default 570).
: "${OUT:?set OUT}" "${BUDGET_S:=570}"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
timeout 300 python3 -m experiments.bench.sac_vs_brax --task pusher --steps 600000 2>&1 | tail -n 12
left=$((BUDGET_S - SECONDS - 75))  # eval, option picture and tarball after training
echo "training for at most ${left}s"
TRAIN_S=$left bash scripts/gpu_pusher_hidio.sh

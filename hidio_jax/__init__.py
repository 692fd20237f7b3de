"""HIDIO's learning system on the MJX tasks of envs_mjx: SAC (sac.py) and HIDIO's scheduler, worker and
discriminator (agents/, discriminator.py, features.py), the on-device replay (replay.py), the scanned
rollout-train chunk (loop.py) and the host loop that drives it (runner.py), built from one typed config (config.py,
experiment.py) and run by `make train` (train.py) with checkpoints (checkpoint.py) and evaluation (evaluate.py,
eval_checkpoint.py)."""

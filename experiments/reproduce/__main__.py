"""`python -m experiments.reproduce --task <task> [driver flags]`: the per-task scripts behind one entry point
(`make reproduce ENV=pusher`), with the task's name checked and its aliases accepted (kickball, goaltask)."""

import sys

import envs_mjx
from experiments.reproduce.driver import main
from hidio_jax import clock

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--task" not in argv or argv.index("--task") + 1 >= len(argv):
        sys.exit(f"usage: python -m experiments.reproduce --task {{{','.join(envs_mjx.NAMES)}}} [options]")
    i = argv.index("--task")
    try:
        task = envs_mjx.canonical_name(argv[i + 1])
    except ValueError as e:
        sys.exit(f"error: {e}")
    # --time-limit counts from the process's start: the imports and jax's start-up are part of the command.
    sys.exit(main(task, argv[:i] + argv[i + 2:], started=clock.process_start()))

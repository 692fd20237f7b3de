"""When this process started, so that a command's `--time-limit` counts the whole command: Python's imports and
jax's start-up come before the training loop's own clock starts (2.6 s on 2 CPU cores; 12-17 s on the GPU machine,
measured where a watchdog's abort caught a run), and a limit counted from the loop left that much less of
the command's margin to the stop's checkpoint."""

import os
import time


def process_age_s() -> float:
    """Seconds since this process started, from Linux's /proc; 0 where that cannot be read (the limit then counts
    from the caller's clock, as before)."""
    try:
        with open("/proc/self/stat") as f:
            # Fields after the command name (which may hold spaces, in parentheses) start at field 3; the
            # start time, in clock ticks after boot, is field 22.
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            uptime_s = float(f.read().split()[0])
        return max(0.0, uptime_s - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def process_start() -> float:
    """The process's start on the time.perf_counter() clock: where a command-line time limit counts from."""
    return time.perf_counter() - process_age_s()

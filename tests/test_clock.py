"""hidio_jax/clock.py: the process's age, where a command-line --time-limit counts from."""

import os
import subprocess
import sys


def test_the_process_clock_counts_from_the_process_start():
    code = "import time; time.sleep(1.0); from hidio_jax import clock; print(clock.process_age_s())"
    age = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                               cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__)))).stdout)
    assert 1.0 <= age < 30.0  # the sleep and the interpreter's start, not 0 (unread) nor the machine's uptime

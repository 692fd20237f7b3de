"""The paper's pusher results: `python -m experiments.reproduce.pusher [--time-limit S] [--seeds 3]`
(experiments/reproduce/driver.py says what it trains and writes)."""

import sys

from experiments.reproduce.driver import main
from hidio_jax import clock

if __name__ == "__main__":
    sys.exit(main("pusher", started=clock.process_start()))

"""Many runs of one config family trained in one compiled program: their states stacked on a leading run axis
and the loop's iteration vmapped over it, as PureJaxRL trains many seeds at once.

Runs may differ in `VARYING`: loop.seed (a key in the state) and, for HIDIO, hidio.option_length (K),
hidio.feature and hidio.shortsighted (`OptionHypers` values in the state; shapes hold the largest K and the
longest feature, zero padded) and hidio.pretrain_steps (a `PretrainClock` value, in every run's state where
one run pre-trains: 0 there is joint training). Every other field must match, since it fixes a shape (envs,
replay, networks, batch) or is a constant of the program (learning rates, gamma, warm-up). Each run starts
from the state it would start from alone (`Trainer.init` with its own agent, zero padded) and takes the same
keys, so it gives the results it gives alone up to float rounding (tests/test_sweep.py states the tolerance).

    runs = BatchedRuns.build([cfg_a, cfg_b, ...])
    state = runs.init()                      # leaves [R, ...]
    state, metrics = runs.chunk(state)       # one jitted, donated call: scan(vmap(iteration)); metrics [T, R]
    evals = runs.evaluate(state.agent, keys) # [R] per-run evaluation

On several devices (`BatchedRuns.build(configs, devices=N)`) the runs are spread over them, R / N per device:
the run axis is sharded and each device vmaps over its own runs under shard_map, with no communication between
devices (the runs are independent), so a run's result does not depend on where it trains.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from jax.sharding import PartitionSpec as P

from hidio_jax import parallel
from hidio_jax.config import ExperimentConfig
from hidio_jax.evaluate import eval_key, make_evaluator
from hidio_jax.experiment import build
from hidio_jax.loop import TRACE_COUNTS, Trainer, TrainState, once_options, scan_packed

VARYING = ("loop.seed", "hidio.option_length", "hidio.feature", "hidio.shortsighted", "hidio.pretrain_steps")


def shared_config(configs: list[ExperimentConfig]) -> dict:
    """The flattened config that all runs share; raises ValueError naming a field in which two runs differ."""
    if not configs:
        raise ValueError("no runs to batch")
    flat = [_flatten(c.to_dict()) for c in configs]
    for key in flat[0]:
        if key in VARYING:
            continue
        values = {repr(f.get(key)) for f in flat}
        if len(values) > 1:
            raise ValueError(f"runs batched into one program may differ only in {list(VARYING)}; "
                             f"they differ in {key}: {sorted(values)}")
    return {k: v for k, v in flat[0].items() if k not in VARYING}


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@dataclasses.dataclass(frozen=True)
class BatchedRuns:
    configs: tuple[ExperimentConfig, ...]
    env: Any
    agent: Any  # the family's agent: shapes for every run
    run_agents: tuple  # one per run: the family's shapes, the run's own option settings
    trainer: Trainer
    evaluate_one: Any  # unjitted (agent_state, key) -> metrics, for one run
    mesh: Any = None  # several devices: the run axis is sharded over this 1-D mesh
    chunk: Any = dataclasses.field(init=False, repr=False, compare=False)
    evaluate: Any = dataclasses.field(init=False, repr=False, compare=False)

    @classmethod
    def build(cls, configs: list[ExperimentConfig], devices: int = 1) -> BatchedRuns:
        """`devices`: spread the runs over this many local devices (the number of runs a multiple of it)."""
        configs = tuple(configs)
        shared_config(list(configs))
        if configs[0].loop.devices > 1:
            raise ValueError(f"runs batched into one program are spread over devices by run, not split by env; "
                             f"loop.devices={configs[0].loop.devices} is not supported there (use 1, and "
                             f"devices= for the runs)")
        if devices < 1 or len(configs) % devices:
            raise ValueError(f"{len(configs)} runs do not spread evenly over devices={devices}: "
                             f"use a divisor of {len(configs)}")
        mesh = parallel.make_mesh(devices) if devices > 1 else None
        base = build(configs[0])
        agent = base.agent
        run_agents = (agent,) * len(configs)
        if configs[0].algo == "hidio":
            hs = [c.hidio for c in configs]
            features = tuple(dict.fromkeys(h.feature for h in hs))
            agent = agent.with_shapes(max(h.option_length for h in hs), min(h.option_length for h in hs), features)
            agent = dataclasses.replace(agent, pretrain_clock=any(h.pretrain_steps > 0 for h in hs))
            run_agents = tuple(agent.with_run(h.option_length, h.feature, h.shortsighted, h.pretrain_steps)
                               for h in hs)
        trainer = dataclasses.replace(base.trainer, agent=agent)
        loop = configs[0].loop
        evaluate_one = make_evaluator(base.env, agent, loop.eval_episodes, loop.action_repeat, jit=False)
        return cls(configs, base.env, agent, run_agents, trainer, evaluate_one, mesh)

    def __post_init__(self):
        chunk, evaluate, placed = self._chunk, jax.vmap(self.evaluate_one), {}
        if self.mesh is not None:
            runs, steps_runs = P(parallel.AXIS), P(None, parallel.AXIS)  # state [R, ...]; metrics [T, R]
            chunk = parallel.shard_map(chunk, self.mesh, (runs,), (runs, steps_runs))
            evaluate = parallel.shard_map(evaluate, self.mesh, (runs, runs), runs)
            placed = {"out_shardings": parallel.shardings(self.mesh, (runs, steps_runs))}  # see parallel.shardings
        object.__setattr__(self, "chunk", jax.jit(chunk, donate_argnums=0, **placed))
        object.__setattr__(self, "evaluate", jax.jit(evaluate))

    @property
    def num_runs(self) -> int:
        return len(self.configs)

    def init(self) -> TrainState:
        """Every run's state as it would start alone (seed from its config), stacked on a leading run axis."""
        states = [self.trainer.init(jax.random.PRNGKey(c.loop.seed), agent=a)
                  for c, a in zip(self.configs, self.run_agents, strict=True)]
        # One program (eagerly, a stack of each leaf shape would be compiled on its own).
        state = jax.jit(lambda *s: jax.tree_util.tree_map(lambda *x: jnp.stack(x), *s),
                        compiler_options=once_options())(*states)
        if self.mesh is None:
            return state
        return parallel.place(state, self.mesh, jax.tree_util.tree_map(lambda _: P(parallel.AXIS), state))

    def _chunk(self, ts: TrainState):
        TRACE_COUNTS["batched_chunk"] += 1
        iteration = jax.vmap(self.trainer.iteration)
        return scan_packed(lambda s, _: iteration(s), ts, None, length=self.trainer.scan_iterations)

    def eval_keys(self, env_steps: int) -> jax.Array:
        """Each run's eval key, as `hidio_jax.train.run` draws it for that run alone."""
        return jnp.stack([eval_key(c.loop.seed, env_steps) for c in self.configs])


def run_slice(tree, r: int, axis: int = 0):
    """Run r's part of a stacked state or evaluation (run axis 0), or of a chunk's metrics ([T, R]: axis 1)."""
    return jax.tree_util.tree_map(lambda x: x.take(r, axis=axis), tree)

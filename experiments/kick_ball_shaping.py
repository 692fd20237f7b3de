"""KickBall with a potential-based shaping term (Ng, Harada and Russell 1999): a variant for experiments, not the
paper's task, which is why it wraps the library's env instead of being one of its options.

Each step adds w * (Phi(s') - Phi(s)), Phi = -(the ball's distance to the gate's centre + the robot's distance to
the ball), both in the plane; success, termination and the time limit are KickBall's. The question it answers:
does HIDIO learn KickBall when the reward says which way to go? Train it as its own, named row:

    env = KickBallShaping(envs_mjx.make("kick_ball"), weight=1.0)
    exp = hidio_jax.experiment.build(config_lib.experiment_config("kick_ball", "hidio"), env=env)
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper

from envs_mjx.kick_ball import KickBall


class KickBallShaping(Wrapper):
    """A KickBall whose reward carries the shaping term, logged as the metric `reward_shaping`."""

    def __init__(self, env: KickBall, weight: float):
        if not isinstance(env.unwrapped, KickBall):
            raise TypeError(f"KickBallShaping wraps a KickBall, got {type(env.unwrapped).__name__}")
        if not (math.isfinite(weight) and weight >= 0):
            raise ValueError(f"weight must be a finite number >= 0 (0: the sparse task), got {weight}")
        super().__init__(env)
        self.weight = float(weight)
        self.task_metrics = (*env.task_metrics, "reward_shaping")

    @property
    def metric_names(self) -> tuple[str, ...]:
        return (*self.env.metric_names, "reward_shaping")

    def potential(self, data) -> jax.Array:
        task = self.env.unwrapped
        ball, (xy, _) = task.ball_pos(data)[:2], task.robot_pose(data)
        gate = jnp.array([task.config.gate_x, 0.0], jnp.float32)
        return -(jnp.linalg.norm(ball - gate) + jnp.linalg.norm(xy - ball))

    def reset(self, rng: jax.Array) -> State:
        # Reset and step states keep one structure (a scan carries them): the term is there from the start.
        state = self.env.reset(rng)
        return state.replace(metrics={**state.metrics, "reward_shaping": jnp.zeros((), jnp.float32)})

    def step(self, state: State, action: jax.Array) -> State:
        nxt = self.env.step(state, action)
        # A step the physics could not make keeps the state before it, so its term is 0, as its reward is.
        term = self.weight * (self.potential(nxt.pipeline_state) - self.potential(state.pipeline_state))
        return nxt.replace(reward=nxt.reward + term, metrics={**nxt.metrics, "reward_shaping": term})

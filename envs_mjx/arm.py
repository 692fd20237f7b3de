"""What Reacher and Pusher share: a 7-DoF PR2 arm, a sparse 'within radius' reward and a torque penalty."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import State

from envs_mjx.base import MjxEnv


class ArmTask(MjxEnv):
    """Reward 1 while `distance(data) <= success_radius`, minus action_cost * ||torque_scale * a||^2.

    No early termination: success is the goal condition at the final step, which the evaluator reads off
    `metrics['success']` of the last step of the episode.
    """

    task_metrics = ("reward_goal", "reward_action", "distance")

    def distance(self, data) -> jax.Array:
        raise NotImplementedError

    def _task_step(self, state: State, data, action):
        c = self.config
        dist = self.distance(data)
        hit = (dist <= c.success_radius).astype(jnp.float32)
        action_term = -c.action_cost * jnp.sum(jnp.square(c.torque_scale * action))
        terms = {"reward_goal": hit, "reward_action": action_term, "distance": dist}
        return self._observe(data, state.info), hit + action_term, jnp.zeros(()), hit, terms, state.info

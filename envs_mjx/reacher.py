"""Reacher: the 7-DoF PR2 arm brings its end effector within 0.25 m of a random goal (ENVS.md, paper Section 4)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from envs_mjx.arm import ArmConfig, ArmTask


@dataclasses.dataclass(frozen=True)
class ReacherConfig(ArmConfig):
    episode_length: int = 100
    timestep: float = 0.01
    n_substeps: int = 2
    integrator: str = "euler"
    iterations: int = 2
    ls_iterations: int = 4
    goal_center: tuple[float, float, float] = (0.0, 0.25, 0.0)
    goal_std: float = 0.1
    success_radius: float = 0.25
    torque_scale: float = 20.0  # the motors' gear: torque = 20 * action; the penalty uses the torque
    action_cost: float = 1e-4


class Reacher(ArmTask):
    xml_name = "reacher.xml"
    config_cls = ReacherConfig
    ORIGINAL_PHYSICS = {"integrator": "rk4", "iterations": 20, "ls_iterations": 50, "eulerdamp": True}
    _obs_size = 17
    _action_size = 7

    def __init__(self, config: ReacherConfig | None = None):
        super().__init__(config)
        self._ee = self.site_id("ee")
        self._goal = self.mocap_id("goal")

    def _reset_task(self, rng):
        c = self.config
        goal = jnp.asarray(c.goal_center, jnp.float32) + c.goal_std * jax.random.normal(rng, (3,), jnp.float32)
        mocap = self._init_data.mocap_pos.at[self._goal].set(goal)
        return jnp.zeros(7, jnp.float32), jnp.zeros(7, jnp.float32), mocap, {}

    def _observe(self, data, info):
        return jnp.concatenate([data.qpos, data.mocap_pos[self._goal], data.qvel]).astype(jnp.float32)

    def distance(self, data) -> jax.Array:
        return jnp.linalg.norm(data.site_xpos[self._ee] - data.mocap_pos[self._goal])

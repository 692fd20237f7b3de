"""PointMass: a point mass on two slide joints brings itself within 0.1 of a random goal in the plane. Not one of
the paper's tasks: the cheapest real MJX task (2 joints, no contacts), on which the tests of the training
machinery (devices, processes, checkpoints, sweeps) compile their programs in a fraction of Reacher's time. The
reward and success are the arms' (envs_mjx/arm.py): 1 while within the radius, minus an action cost."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from envs_mjx.arm import ArmConfig, ArmTask


@dataclasses.dataclass(frozen=True)
class PointMassConfig(ArmConfig):
    episode_length: int = 50
    timestep: float = 0.02
    n_substeps: int = 2
    iterations: int = 1
    ls_iterations: int = 1
    success_radius: float = 0.1
    goal_range: float = 0.8  # the goal is drawn uniformly in [-goal_range, goal_range]^2
    torque_scale: float = 2.0  # the motors' gear; the penalty uses the force
    action_cost: float = 1e-3


class PointMass(ArmTask):
    xml_name = "point_mass.xml"
    config_cls = PointMassConfig
    ORIGINAL_PHYSICS = {}
    _obs_size = 6
    _action_size = 2

    def __init__(self, config: PointMassConfig | None = None):
        super().__init__(config)
        self._tip = self.site_id("tip")
        self._goal = self.mocap_id("goal")

    def _reset_task(self, rng):
        r = self.config.goal_range
        goal = jax.random.uniform(rng, (2,), jnp.float32, -r, r)
        mocap = self._init_data.mocap_pos.at[self._goal].set(jnp.concatenate([goal, jnp.zeros(1, jnp.float32)]))
        return jnp.zeros(2, jnp.float32), jnp.zeros(2, jnp.float32), mocap, {}

    def _observe(self, data, info):
        return jnp.concatenate([data.qpos, data.qvel, data.mocap_pos[self._goal, :2]]).astype(jnp.float32)

    def distance(self, data) -> jax.Array:
        return jnp.linalg.norm(data.site_xpos[self._tip] - data.mocap_pos[self._goal])

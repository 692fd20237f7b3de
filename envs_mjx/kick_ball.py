"""KickBall: push a ball into the gate at x = -5 among 3 distractors; world-frame observations (ENVS.md).

Success: ball centre x < gate_x and |y| < gate_half_width: +1, episode ends. No failure condition.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.envs.base import State

from envs_mjx.diff_drive import DiffDriveConfig, DiffDriveTask, place_objects, polar_sampler

BALL_RADIUS = 0.127  # fixed by the model (assets/kick_ball.xml)


@dataclasses.dataclass(frozen=True)
class KickBallConfig(DiffDriveConfig):
    episode_length: int = 200
    num_distractors: int = 3
    placement_radius: float = 2.0  # distractors at rho ~ U(0, 2) around the agent
    ball_half_extent: float = 1.0  # ball uniform in [-1, 1]^2 ...
    # ... but not on the robot: the spec's square contains the chassis, and a ball placed inside it is shot out
    # by the contact solver. Candidates closer than this to the robot's frame origin are rejected.
    ball_min_agent_distance: float = 0.5
    gate_x: float = -5.0
    gate_half_width: float = 1.0
    # ENVS.md's observation gives the heading as roll/pitch/yaw, the yaw wrapped to [-pi, pi]: it jumps by 2 pi
    # where the robot faces -x, the way to the gate. True puts (sin yaw, cos yaw, 0) in those three slots (roll and
    # pitch are always 0 for the planar base), the same 30 dims, continuous in the heading.
    heading_sin_cos: bool = False

    def validate(self) -> None:
        super().validate()
        if self.num_distractors != 3:
            raise ValueError(f"kick_ball's model has 3 distractors, got num_distractors={self.num_distractors}")


class KickBall(DiffDriveTask):
    xml_name = "kick_ball.xml"
    config_cls = KickBallConfig
    task_metrics = ("reward_goal", "reward_action", "reward_distractor", "ball_x")
    distractor_bodies = tuple(f"distractor{i}" for i in range(3))
    _obs_size = 30

    def __init__(self, config: KickBallConfig | None = None):
        super().__init__(config)
        self._ball_body = self.body_id("ball")
        self._gate_body = self.body_id("gate")

    def _reset_task(self, rng):
        c = self.config
        k_ball, k_dis = jax.random.split(rng)
        agent = jnp.zeros((1, 2), jnp.float32)

        def ball_sampler(key, count):
            return jax.random.uniform(key, (count, 2), jnp.float32, -c.ball_half_extent, c.ball_half_extent)

        ball_cfg = dataclasses.replace(c, min_separation=c.ball_min_agent_distance)
        ball = place_objects(k_ball, 1, ball_sampler, agent, ball_cfg)
        dis = place_objects(k_dis, c.num_distractors, polar_sampler(c.placement_radius, agent[0]),
                            jnp.concatenate([agent, ball]), c)
        mocap = self._init_data.mocap_pos.at[self._distractors, :2].set(dis)
        ball_q = jnp.concatenate([ball[0], jnp.array([BALL_RADIUS, 1.0, 0.0, 0.0, 0.0])])
        qpos = jnp.concatenate([jnp.zeros(3), ball_q]).astype(jnp.float32)
        info = {"wheel_angle": jnp.zeros(2), "wheel_speed": jnp.zeros(2)}
        return qpos, jnp.zeros(9, jnp.float32), mocap, info

    def ball_pos(self, data):
        return data.qpos[3:6]

    def _observe(self, data, info):
        xy, yaw = self.robot_pose(data)
        gate = data.xpos[self._gate_body]
        z3 = jnp.zeros(3)
        if self.config.heading_sin_cos:
            heading = jnp.stack([jnp.sin(yaw), jnp.cos(yaw), 0.0])
        else:
            heading = jnp.stack([0.0, 0.0, jnp.arctan2(jnp.sin(yaw), jnp.cos(yaw))])
        parts = [
            self.ball_pos(data), data.qvel[3:6],  # ball position, linear velocity
            gate, z3,  # gate position, linear velocity (static)
            jnp.concatenate([xy, jnp.zeros(1)]), heading,
            jnp.concatenate([data.qvel[:2], jnp.zeros(1)]), jnp.stack([0.0, 0.0, data.qvel[2]]),
            jnp.sin(info["wheel_angle"]), jnp.cos(info["wheel_angle"]), info["wheel_speed"],
        ]
        return jnp.concatenate(parts).astype(jnp.float32)

    def _task_step(self, state: State, data, action):
        c = self.config
        ball = self.ball_pos(data)
        success = (ball[0] < c.gate_x) & (jnp.abs(ball[1]) < c.gate_half_width)
        goal_term = success.astype(jnp.float32)
        terms = {"reward_goal": goal_term, **self.penalties(data, action), "ball_x": ball[0]}
        reward = goal_term + terms["reward_action"] + terms["reward_distractor"]
        info = self.advance_wheels(state.info, action)
        return self._observe(data, info), reward, goal_term, goal_term, terms, info

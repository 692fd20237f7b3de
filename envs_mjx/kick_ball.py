"""KickBall: push a ball into the gate at x = -5 among 3 distractors; world-frame observations (docs/tasks.md).

Success: the ball's x < gate_x and |y| < gate_half_width: +1, episode ends. No failure condition, as in the authors'
code. A variant for an experiment wraps this env (experiments/kick_ball_shaping.py).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import State

from envs_mjx.diff_drive import DiffDriveConfig, DiffDriveTask, place_objects, polar_sampler

BALL_RADIUS = 0.127  # fixed by the model (assets/kick_ball.xml)


@dataclasses.dataclass(frozen=True)
class KickBallConfig(DiffDriveConfig):
    episode_length: int = 200
    # 1/120 s: the ball's bounce needs its contact resolved over several steps (assets/kick_ball.xml).
    timestep: float = 1.0 / 120.0
    n_substeps: int = 12
    placement_radius: float = 2.0  # distractors at rho ~ U(0, 2) around the agent
    ball_half_extent: float = 1.0  # ball uniform in [-1, 1]^2 ...
    # Candidates closer than this to the robot's axle midpoint are rejected. 0, as the authors' code: the square
    # holds the chassis, and a ball drawn inside it is pushed out by the contacts on the first steps, as in Gazebo.
    ball_min_agent_distance: float = 0.0
    gate_x: float = -5.0
    gate_half_width: float = 1.0
    # The ball's moment of inertia about its centre, kg m^2, the same about every axis: the SDF's 0.003226667
    # (4/3 m r^2; a solid sphere's would be 2/5 m r^2 = 0.000968). A ball kicked into a slide rolls on at
    # v / (1 + I / (m r^2)), 0.43 of the kick's speed with the SDF's inertia, 0.71 with a solid sphere's (0).
    ball_inertia: float = 0.003226667

    def validate(self) -> None:
        super().validate()
        if not (math.isfinite(self.ball_inertia) and self.ball_inertia >= 0):
            raise ValueError(f"ball_inertia must be a finite moment of inertia >= 0 in kg m^2 (0: the geom's solid "
                             f"sphere; the default is the SDF's 0.00323), got {self.ball_inertia}")


class KickBall(DiffDriveTask):
    xml_name = "kick_ball.xml"
    config_cls = KickBallConfig
    # ball_out: the ball is past x = arena_half, on the side with no wall, where nothing sends it back; the floor
    # has no rolling resistance, so a kicked ball rolls on (a random policy loses it in about 1 episode in 5).
    task_metrics = ("reward_goal", "reward_action", "reward_distractor", "ball_x", "ball_speed", "ball_out")
    distractor_bodies = ("coke_can", "table", "car_wheel")  # SocialRobot's, in its placement order
    goal_body = "ball"
    _obs_size = 30

    def __init__(self, config: KickBallConfig | None = None):
        super().__init__(config)
        self._ball_body = self.body_id("ball")
        self._gate_body = self.body_id("gate")

    def build_model(self, config: KickBallConfig) -> mujoco.MjModel:
        model = super().build_model(config)
        ball = model.body("ball").id
        model.body_inertia[ball] = config.ball_inertia or 0.4 * model.body_mass[ball] * BALL_RADIUS ** 2
        # What the compiler derived from the inertia: C MuJoCo's cached mass-matrix entries of the ball (without
        # this it steps the old ball) and dof_invweight0, which scales the contacts' softness (MJX's as well).
        mujoco.mj_setConst(model, mujoco.MjData(model))
        return model

    def _reset_task(self, rng):
        c = self.config
        k_ball, k_dis = jax.random.split(rng)
        agent = jnp.zeros((1, 2), jnp.float32)

        def ball_sampler(key, count):
            return jax.random.uniform(key, (count, 2), jnp.float32, -c.ball_half_extent, c.ball_half_extent)

        ball_cfg = dataclasses.replace(c, min_separation=c.ball_min_agent_distance)
        ball = place_objects(k_ball, 1, ball_sampler, agent, ball_cfg)
        dis = place_objects(k_dis, len(self.distractor_bodies), polar_sampler(c.placement_radius, agent[0]),
                            jnp.concatenate([agent, ball]), c)
        qpos, mocap = self.place(self._qpos0.at[:3].set(0.0), self._init_data.mocap_pos,
                                 (self.goal_body, *self.distractor_bodies), jnp.concatenate([ball, dis]))
        info = {"wheel_angle": jnp.zeros(2), "wheel_speed": jnp.zeros(2)}
        return qpos, jnp.zeros(self.mj_model.nv, jnp.float32), mocap, info

    def ball_pos(self, data):
        """The ball's model frame, as SocialRobot observes and scores it: on the ground below the ball's centre."""
        return data.qpos[3:6] - jnp.array([0.0, 0.0, BALL_RADIUS])

    def _observe(self, data, info):
        xy, yaw = self.robot_pose(data)
        ball, ball_vel, gate = self.ball_pos(data), data.qvel[3:6], data.xpos[self._gate_body]
        robot_vel, z1, z3 = data.qvel[:2], jnp.zeros(1), jnp.zeros(3)
        heading = jnp.stack([0.0, 0.0, jnp.arctan2(jnp.sin(yaw), jnp.cos(yaw))])
        parts = [
            ball, ball_vel,  # ball position, linear velocity
            gate, z3,  # gate position, linear velocity (static)
            jnp.concatenate([xy, z1]), heading,
            jnp.concatenate([robot_vel, z1]), jnp.stack([0.0, 0.0, data.qvel[2]]),
            jnp.sin(info["wheel_angle"]), jnp.cos(info["wheel_angle"]), info["wheel_speed"],
        ]
        return jnp.concatenate(parts).astype(jnp.float32)

    def _task_step(self, state: State, data, action):
        c = self.config
        ball = self.ball_pos(data)
        success = (ball[0] < c.gate_x) & (jnp.abs(ball[1]) < c.gate_half_width)
        goal_term = success.astype(jnp.float32)
        terms = {"reward_goal": goal_term, **self.penalties(data, action), "ball_x": ball[0],
                 "ball_speed": jnp.linalg.norm(data.qvel[3:5]),
                 "ball_out": (ball[0] > c.arena_half).astype(jnp.float32)}
        done = goal_term
        reward = goal_term + terms["reward_action"] + terms["reward_distractor"]
        info = self.advance_wheels(state.info, state.pipeline_state, data)
        return self._observe(data, info), reward, done, success.astype(jnp.float32), terms, info

"""The Pioneer-sized differential-drive robot of GoalTask and KickBall, and what both tasks share.

The robot is a planar base (slide x, slide y, hinge yaw; assets/pioneer.xml) under body-frame velocity servos.
An action is the two wheel speeds in [-1, 1], scaled by `max_wheel_speed`; the servos receive the ideal
diff-drive twist v = r (wL + wR) / 2, omega = r (wR - wL) / track. Wheel angles are integrated from the
commands (KickBall observes them). Measured against an ideal diff-drive integration in
tests/test_diff_drive.py and experiments/bench/physics_agreement.py.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from envs_mjx.base import MjxEnv, TaskConfig


@dataclasses.dataclass(frozen=True)
class DiffDriveConfig(TaskConfig):
    # Control at 10 Hz. The physics step is 12.5 ms, not 25: implicitfast integrates the servos' damping, which
    # the constraint solver does not see, so contacts push back on a robot 1 + h kv / m times heavier than it is
    # (5.4x along the drive, 45x along the grip at 25 ms). At 25 ms the robot sank up to 0.39 m into a wall and
    # drove straight through a distractor at full speed; at 12.5 ms, 0.10 m and 0.09 m at most
    # (experiments/bench/wall_check.py), for about twice the physics.
    timestep: float = 0.0125
    n_substeps: int = 8
    integrator: str = "implicitfast"  # the servos are stiff: their damping must be integrated implicitly
    iterations: int = 4
    ls_iterations: int = 4
    max_wheel_speed: float = 30.0  # rad/s at |action| = 1, the original velocity controller's limit
    # 0 (ENVS.md, the paper's appendix): an action is the wheels' speed, reached within the step. A time constant
    # tau > 0 (seconds): a departure, for finding out why KickBall falls short (experiments/results/KICKBALL.md). The
    # reference's Pioneer is torque-driven (SocialRobot's `use_pid: false`): it speeds up over several steps and drifts.
    # Here the wheels' speed then follows the action through a first-order lag, as a wheel under a torque against
    # viscous friction does: w <- w + (1 - exp(-dt / tau)) (action * max_wheel_speed - w).
    drive_time_constant: float = 0.0
    wheel_radius: float = 0.11
    track: float = 0.34
    arena_half: float = 5.0  # objects are placed within |x|, |y| <= arena_half
    min_separation: float = 0.5  # rejection radius around the agent and every object already placed
    distractor_radius: float = 0.5  # -distractor_penalty per step per distractor closer than this; 0 disables
    distractor_penalty: float = 0.5
    action_cost: float = 0.01
    placement_candidates: int = 64  # rejection sampling draws this many candidates per object, keeps the first valid

    def validate(self) -> None:
        super().validate()
        if not (math.isfinite(self.drive_time_constant) and self.drive_time_constant >= 0):
            raise ValueError(f"drive_time_constant must be a finite number of seconds >= 0 (0: speed control), "
                             f"got {self.drive_time_constant}")


def wheel_twist(action: jax.Array, c: DiffDriveConfig) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Wheel speeds (rad/s) and the ideal diff-drive (v, omega) for an action in [-1, 1]^2 (left, right)."""
    w = action * c.max_wheel_speed
    v = c.wheel_radius * (w[0] + w[1]) / 2.0
    omega = c.wheel_radius * (w[1] - w[0]) / c.track
    return w, v, omega


def rotate_to_body(vec_xy: jax.Array, yaw: jax.Array) -> jax.Array:
    """World-frame xy vectors (..., 2) into the frame of a robot heading `yaw`."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    x, y = vec_xy[..., 0], vec_xy[..., 1]
    return jnp.stack([c * x + s * y, -s * x + c * y], axis=-1)


def place_objects(rng, n, sample, avoid, c: DiffDriveConfig) -> jax.Array:
    """Rejection-sample n points one after another, each within the arena and `min_separation` from the points
    in `avoid` (m, 2) and those placed before it. `sample(key, count) -> (count, 2)` proposes candidates;
    the first valid one is kept. With 64 candidates the chance that none is valid is below 1e-12 for both
    tasks' samplers; should it happen, the last candidate is kept (never a NaN or a cached position)."""
    placed = avoid
    out = []
    for key in jax.random.split(rng, n):
        cand = sample(key, c.placement_candidates)
        inside = jnp.all(jnp.abs(cand) <= c.arena_half, axis=-1)
        gaps = jnp.linalg.norm(cand[:, None, :] - placed[None, :, :], axis=-1)
        ok = inside & jnp.all(gaps >= c.min_separation, axis=-1)
        idx = jnp.where(jnp.any(ok), jnp.argmax(ok), c.placement_candidates - 1)
        out.append(cand[idx])
        placed = jnp.concatenate([placed, cand[idx][None]], axis=0)
    return jnp.stack(out)


def polar_sampler(max_radius: float, center: jax.Array):
    """Candidates at center + rho (cos phi, sin phi), rho ~ U(0, max_radius), phi ~ U(0, 2 pi) (ENVS.md)."""

    def sample(key, count):
        k_r, k_p = jax.random.split(key)
        rho = jax.random.uniform(k_r, (count,), jnp.float32, 0.0, max_radius)
        phi = jax.random.uniform(k_p, (count,), jnp.float32, 0.0, 2 * jnp.pi)
        return center + jnp.stack([rho * jnp.cos(phi), rho * jnp.sin(phi)], axis=-1)

    return sample


class DiffDriveTask(MjxEnv):
    """Shared by GoalTask and KickBall: robot qpos/qvel come first in the model (root_x, root_y, root_yaw)."""

    _action_size = 2
    # The reference for the agreement check: MuJoCo's default 2 ms step and 100 / 50 solver iterations. Explicit
    # Euler cannot carry the stiff servos at any practical step, so implicitfast stays.
    ORIGINAL_PHYSICS = {"integrator": "implicitfast", "timestep": 0.002, "n_substeps": 50,
                        "iterations": 100, "ls_iterations": 50}
    distractor_bodies: tuple[str, ...] = ()

    def __init__(self, config: DiffDriveConfig | None = None):
        super().__init__(config)
        self._distractors = jnp.asarray([self.mocap_id(b) for b in self.distractor_bodies])

    def _ctrl(self, action):
        _, v, omega = wheel_twist(action, self.config)
        return jnp.stack([v, jnp.zeros_like(v), omega])  # actuators: drive, grip, turn

    def wheel_command(self, info: dict, action) -> jax.Array:
        """The wheels' speed this step, in action units: the action itself, or it through the drive's lag."""
        tau = self.config.drive_time_constant
        if tau == 0:
            return action
        gain = 1.0 - math.exp(-self.dt / tau)
        now = info["wheel_speed"] / self.config.max_wheel_speed
        return now + gain * (action - now)

    def _state_ctrl(self, state, action):
        return self._ctrl(self.wheel_command(state.info, action))

    @staticmethod
    def robot_pose(data) -> tuple[jax.Array, jax.Array]:
        return data.qpos[:2], data.qpos[2]

    def distractor_xy(self, data) -> jax.Array:
        return data.mocap_pos[self._distractors, :2]

    def penalties(self, data, action) -> dict[str, jax.Array]:
        c = self.config
        xy, _ = self.robot_pose(data)
        near = jnp.linalg.norm(self.distractor_xy(data) - xy, axis=-1) < c.distractor_radius
        return {
            "reward_distractor": -c.distractor_penalty * jnp.sum(near.astype(jnp.float32)),
            "reward_action": -c.action_cost * jnp.sum(jnp.square(action)),
        }

    def advance_wheels(self, info: dict, action) -> dict:
        w, _, _ = wheel_twist(self.wheel_command(info, action), self.config)
        angle = jnp.mod(info["wheel_angle"] + w * self.dt, 2 * jnp.pi)
        return {**info, "wheel_angle": angle, "wheel_speed": w}

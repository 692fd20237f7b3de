"""The differential-drive robot and KickBall measured against a wheeled reference of SocialRobot's models.

    python -m experiments.fidelity.pioneer [--sequences 100] [--episodes 300]

The reference is C MuJoCo at the original's 2.5 ms step running a full wheeled model written here from the SDFs
(`reference_xml`): a free chassis (5.67 kg, the SDF's inertia, the box and the frictionless caster), the camera
link with SDF's default inertial (1 kg, unit inertia; the SDF gives it none), two hinge wheels (1.5 kg, their
inertia) with torque motors limited to +-1 N m and the 100 rad/s limit applied as Gazebo applies a joint's
(no torque that drives the wheel past it), floor contacts, the arena's walls, the gate and the ball (0.15 kg, the
SDF's inertia, a restitution of about 0.6). Each wheel meets the floor at one point, the middle of its tread (a
sphere of its radius that meets the floor only), and the ball as its cylinder; the friction is elliptic, 1e5 at
the tread as in the SDF, 1 elsewhere (Gazebo's default). Our MJX tasks run the same actions from the same states,
and the checks print one table per task with their bounds (docs/fidelity.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import envs_mjx
from experiments.fidelity.report import Check, format_table, write_report
from hidio_jax.evaluate import binomial_ci

REFERENCE_STEP = 0.0025  # SocialRobot's max_sim_step_time
CONTROL_DT = 0.1
AXLE = np.array([0.1, 0.0, -0.05])  # the wheel axle's midpoint in the chassis frame (SDF: wheels at x 0.1, z 0.11)
PARKED = (30.0, 30.0)  # the ball, out of everyone's way, for the robot's own checks
BALL_RADIUS = 0.127


def reference_xml(camera: bool = True, ball_solref: tuple[float, float] = (0.05, 0.18)) -> str:
    """The wheeled reference in the KickBall arena (the module's docstring). `camera` False drops the camera
    link's default inertial. The ball's contacts bounce through their damping ratio: 0.18 at a 0.05 s time
    constant gives a restitution of 0.57-0.63 at 0.5-4 m/s at the 2.5 ms step (measured by `bounce`)."""
    cam = ('<body name="camera_link" pos="0.25 0 0.09"><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>'
           if camera else "")
    tc, zeta = ball_solref

    def wheel(side: str, y: float) -> str:
        return (f'<body name="{side}_wheel" pos="0.1 {y} -0.05"><joint name="{side}" type="hinge" axis="0 1 0"/>'
                f'<inertial pos="0 0 0" mass="1.5" diaginertia="0.0051 0.009 0.0051"/>'
                f'<geom name="{side}_tread" type="sphere" size="0.11" contype="2" conaffinity="0" '
                f'friction="1e5 0 0" priority="1"/>'
                f'<geom name="{side}_wheel" type="cylinder" size="0.11 0.025" zaxis="0 1 0" contype="4" '
                f'conaffinity="0"/></body>')

    return f"""<mujoco model="pioneer2dx_reference">
  <option timestep="{REFERENCE_STEP}" integrator="Euler" cone="elliptic" iterations="50" ls_iterations="50"/>
  <default><geom contype="0" conaffinity="0" friction="1 0.005 0.0001"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="50 50 0.1" conaffinity="3"/>
    <geom name="wall_left" type="box" pos="-2 5.7 1.4" size="3.75 0.1 1.4" conaffinity="12"/>
    <geom name="wall_right" type="box" pos="-2 -5.7 1.4" size="3.75 0.1 1.4" conaffinity="12"/>
    <geom name="wall_back0" type="box" pos="-5.7 2 1.4" size="0.1 3.75 1.4" conaffinity="12"/>
    <geom name="wall_back1" type="box" pos="-5.7 -2 1.4" size="0.1 3.75 1.4" conaffinity="12"/>
    <body name="gate" pos="-5 0 0">
      <geom name="post_left" type="cylinder" pos="0 1.05 0.45" size="0.05 0.45" conaffinity="12"/>
      <geom name="post_right" type="cylinder" pos="0 -1.05 0.45" size="0.05 0.45" conaffinity="12"/>
      <geom name="net_left" type="box" pos="-0.25 1.1 0.425" size="0.25 0.02 0.425" conaffinity="12"/>
      <geom name="net_right" type="box" pos="-0.25 -1.1 0.425" size="0.25 0.02 0.425" conaffinity="12"/>
      <geom name="net_back" type="box" pos="-0.52 0 0.425" size="0.02 1.12 0.425" conaffinity="12"/>
    </body>
    <body name="chassis" pos="-0.1 0 0.16"><freejoint name="chassis"/>
      <inertial pos="0 0 0" mass="5.67" diaginertia="0.07 0.08 0.10"/>
      <geom name="chassis" type="box" size="0.2225 0.1385 0.085" contype="4" conaffinity="8"/>
      <geom name="caster" type="sphere" size="0.04" pos="-0.2 0 -0.12" contype="1" condim="1" priority="1"/>
      {cam}
      {wheel("left", 0.17)}
      {wheel("right", -0.17)}
    </body>
    <body name="ball" pos="{PARKED[0]} {PARKED[1]} {BALL_RADIUS}"><freejoint name="ball"/>
      <inertial pos="0 0 0" mass="0.15" diaginertia="0.003226667 0.003226667 0.003226667"/>
      <geom name="ball" type="sphere" size="{BALL_RADIUS}" contype="9" conaffinity="4" solref="{tc} {zeta}"
            priority="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="left" joint="left" ctrlrange="-1 1"/>
    <motor name="right" joint="right" ctrlrange="-1 1"/>
  </actuator>
</mujoco>"""


class Reference:
    """The wheeled reference, stepped as SocialRobot steps its robot: each action held 0.1 s over 40 physics steps,
    the wheel torques re-limited every step. qpos: chassis free joint (7), ball free joint (7), wheels (2)."""

    def __init__(self, camera: bool = True):
        self.model = mujoco.MjModel.from_xml_string(reference_xml(camera))
        self.data = mujoco.MjData(self.model)
        self.substeps = int(round(CONTROL_DT / REFERENCE_STEP))
        m = self.model
        self._wheel_dofs = [m.jnt_dofadr[m.joint(n).id] for n in ("left", "right")]
        self._ball_q = m.jnt_qposadr[m.joint("ball").id]
        self._ball_v = m.jnt_dofadr[m.joint("ball").id]

    def reset(self, robot_xy_yaw=(0.0, 0.0, 0.0), forward_speed: float = 0.0, ball_xy=PARKED, ball_vel_xy=(0, 0)):
        """The robot's axle midpoint at (x, y) facing yaw, rolling at `forward_speed`; the ball at rest on the floor
        at ball_xy (or moving at ball_vel_xy, rolling)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        x, y, yaw = robot_xy_yaw
        c, s = math.cos(yaw), math.sin(yaw)
        d.qpos[0:3] = [x - c * AXLE[0], y - s * AXLE[0], 0.16]
        d.qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        d.qvel[0:2] = [forward_speed * c, forward_speed * s]
        d.qvel[self._wheel_dofs] = forward_speed / 0.11
        b = self._ball_q
        d.qpos[b:b + 3] = [ball_xy[0], ball_xy[1], BALL_RADIUS]
        d.qpos[b + 3:b + 7] = [1.0, 0.0, 0.0, 0.0]
        v = self._ball_v
        d.qvel[v:v + 2] = ball_vel_xy
        d.qvel[v + 3:v + 5] = [-ball_vel_xy[1] / BALL_RADIUS, ball_vel_xy[0] / BALL_RADIUS]  # rolling
        mujoco.mj_forward(m, d)

    def step(self, action) -> None:
        a = np.clip(np.nan_to_num(np.asarray(action, np.float64)), -1.0, 1.0)
        d = self.data
        for _ in range(self.substeps):
            w = d.qvel[self._wheel_dofs]
            d.ctrl[:] = np.where((np.abs(w) >= 100.0) & (a * w > 0), 0.0, a)
            mujoco.mj_step(self.model, d)

    def robot(self) -> np.ndarray:
        """(x, y, yaw) of the axle's midpoint."""
        d = self.data
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, d.qpos[3:7])
        rot = rot.reshape(3, 3)
        p = d.qpos[0:3] + rot @ AXLE
        return np.array([p[0], p[1], math.atan2(rot[1, 0], rot[0, 0])])

    def forward_speed(self) -> float:
        yaw = self.robot()[2]
        return float(self.data.qvel[0] * math.cos(yaw) + self.data.qvel[1] * math.sin(yaw))

    def ball(self) -> np.ndarray:
        b, v = self._ball_q, self._ball_v
        return np.concatenate([self.data.qpos[b:b + 2], self.data.qvel[v:v + 2]])


def reference_runs(actions: np.ndarray, starts: list[dict], camera: bool = True) -> dict[str, np.ndarray]:
    """Each start (Reference.reset's keywords) played with its own action sequence (n, T, 2): the robot's
    (x, y, yaw) and the ball's (x, y, vx, vy) after every env step."""
    ref = Reference(camera)
    robot, ball = [], []
    for acts, start in zip(actions, starts, strict=True):
        ref.reset(**start)
        r, b = [], []
        for a in acts:
            ref.step(a)
            r.append(ref.robot())
            b.append(ref.ball())
        robot.append(r)
        ball.append(b)
    robot = np.asarray(robot)
    robot[..., 2] = np.unwrap(robot[..., 2], axis=-1)  # the turned angle, as our base's hinge counts it
    return {"robot": robot, "ball": np.asarray(ball)}


def _ours_program(env):
    """A jitted batched rollout of our KickBall env from given robot and ball states, the distractors parked far
    away (the reference has none): the robot's (x, y, yaw) and the ball's (x, y, vx, vy) after every env step."""

    def one(key, robot0, fwd0, ball0, actions):
        s = env.reset(key)
        d = s.pipeline_state
        yaw = robot0[2]
        qpos = d.qpos.at[:3].set(robot0).at[3:5].set(ball0[:2]).at[5].set(BALL_RADIUS)
        qpos = qpos.at[6:10].set(jnp.array([1.0, 0.0, 0.0, 0.0]))
        vel = jnp.zeros_like(d.qvel).at[0].set(fwd0 * jnp.cos(yaw)).at[1].set(fwd0 * jnp.sin(yaw))
        vel = vel.at[3:5].set(ball0[2:]).at[6].set(-ball0[3] / BALL_RADIUS).at[7].set(ball0[2] / BALL_RADIUS)
        qpos, mocap = env.park(qpos, d.mocap_pos, env.distractor_bodies)
        s = s.replace(pipeline_state=d.replace(qpos=qpos, qvel=vel, mocap_pos=mocap))

        def body(st, a):
            st = env.step(st, a)
            q, v = st.pipeline_state.qpos, st.pipeline_state.qvel
            return st, (q[:3], jnp.concatenate([q[3:5], v[3:5]]))

        return jax.lax.scan(body, s, actions)[1]

    return jax.jit(jax.vmap(one))


_PROGRAMS: dict = {}


def ours_runs(actions: np.ndarray, starts: list[dict], **env_overrides) -> dict[str, np.ndarray]:
    env = envs_mjx.make("kick_ball", **env_overrides)
    key = tuple(sorted(env_overrides.items()))
    if key not in _PROGRAMS:
        _PROGRAMS[key] = _ours_program(env)
    # Padded to a few shapes (at least 8 runs, a power of two; steps to a multiple of 50), so that the checks share
    # compiled programs: every new shape is a compile of MJX's physics.
    n, steps = len(starts), actions.shape[1]
    rows, cols = max(8, 1 << (n - 1).bit_length()), -(-steps // 50) * 50
    padded = np.zeros((rows, cols, 2), np.float32)
    padded[:n, :steps] = actions
    starts = list(starts) + [{}] * (rows - n)
    robot0 = np.array([s.get("robot_xy_yaw", (0.0, 0.0, 0.0)) for s in starts], np.float32)
    fwd0 = np.array([s.get("forward_speed", 0.0) for s in starts], np.float32)
    ball0 = np.array([[*s.get("ball_xy", PARKED), *s.get("ball_vel_xy", (0.0, 0.0))] for s in starts], np.float32)
    robot, ball = _PROGRAMS[key](jax.random.split(jax.random.PRNGKey(0), rows), robot0, fwd0, ball0,
                                 jnp.asarray(padded))
    return {"robot": np.asarray(robot)[:n, :steps], "ball": np.asarray(ball)[:n, :steps]}


def random_actions(n: int, steps: int, seed: int) -> np.ndarray:
    """i.i.d. uniform actions in [-1, 1]^2, one per env step."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, steps, 2))


def robot_checks(sequences: int = 100, long_sequences: int = 100, seed: int = 0, camera: bool = True,
                 **env_overrides) -> tuple[list[Check], dict]:
    """The robot alone (the ball parked): the same random actions from the origin facing +x, 5 s and 20 s; full
    forward and a spin in place from rest, 1 s."""
    task = "robot"
    short = random_actions(sequences, 50, seed)
    origin = [{} for _ in range(sequences)]
    ref, ours = reference_runs(short, origin, camera), ours_runs(short, origin, **env_overrides)
    err = np.linalg.norm(ours["robot"][..., :2] - ref["robot"][..., :2], axis=-1)
    yaw_err = np.abs(np.angle(np.exp(1j * (ours["robot"][..., 2] - ref["robot"][..., 2]))))
    checks = [
        Check(task, "position error after 1 s, median", float(np.median(err[:, 9])), None, "value", 0.05, "m"),
        Check(task, "position error after 5 s, median", float(np.median(err[:, 49])), None, "value", 0.25, "m"),
    ]
    extra = {"yaw_error_1s_median_rad": float(np.median(yaw_err[:, 9])),
             "yaw_error_5s_median_rad": float(np.median(yaw_err[:, 49])),
             "position_error_5s_p90_m": float(np.percentile(err[:, 49], 90))}
    pushes = np.stack([np.ones((10, 2)), np.tile([[-1.0, 1.0]], (10, 1))])
    r2, o2 = reference_runs(pushes, [{}, {}], camera), ours_runs(pushes, [{}, {}], **env_overrides)

    def speed(run):  # the mean over the tenth step, on both sides alike
        return float(np.linalg.norm(run["robot"][0, 9, :2] - run["robot"][0, 8, :2]) / CONTROL_DT)

    checks += [
        Check(task, "full-forward speed at 1 s", speed(o2), speed(r2), "rel", 0.10, "m/s"),
        Check(task, "spin in place, yaw turned in 1 s", float(o2["robot"][1, 9, 2]), float(r2["robot"][1, 9, 2]),
              "rel", 0.10, "rad"),
    ]
    if not long_sequences:
        return checks, extra
    long = random_actions(long_sequences, 200, seed + 1)
    start = [{} for _ in range(long_sequences)]
    r3, o3 = reference_runs(long, start, camera), ours_runs(long, start, **env_overrides)
    disp_r = float(np.mean(np.linalg.norm(r3["robot"][:, -1, :2], axis=-1)))
    disp_o = float(np.mean(np.linalg.norm(o3["robot"][:, -1, :2], axis=-1)))
    reach_r = float(np.mean(np.min(r3["robot"][:, :, 0], axis=1) < -4.0))
    reach_o = float(np.mean(np.min(o3["robot"][:, :, 0], axis=1) < -4.0))
    checks += [
        Check(task, "random actions, displacement after 200 steps, mean", disp_o, disp_r, "rel", 0.25, "m"),
        Check(task, "random actions, fraction reaching x < -4", reach_o, reach_r, "rel", 0.25),
    ]
    return checks, extra


def bounce(speed: float = 2.0, reference: bool = True, **env_overrides) -> float:
    """The ball rolled at the back wall from 0.5 m off it at `speed`, the robot out of the way: its speed away from
    the wall 0.4 s after the throw over its speed towards it (its own restitution, with the floor's and the wall's
    friction acting on a rolling ball)."""
    start = [{"robot_xy_yaw": (0.0, 4.0, 0.0), "ball_xy": (-5.6 + BALL_RADIUS + 0.5, 3.0),
              "ball_vel_xy": (-speed, 0.0)}]
    acts = np.zeros((1, 4, 2))
    run = reference_runs(acts, start) if reference else ours_runs(acts, start, **env_overrides)
    return float(run["ball"][0, -1, 2] / speed)


def kick(speed: float = 1.5, reference: bool = True, **env_overrides) -> float:
    """The robot coasting at `speed` m/s meets the resting ball 0.3 m ahead of its chassis: the ball's speed 0.5 s
    after, over the robot's speed before."""
    start = [{"forward_speed": speed, "ball_xy": (0.1225 + BALL_RADIUS + 0.3, 0.0)}]
    acts = np.zeros((1, 6, 2))
    run = reference_runs(acts, start) if reference else ours_runs(acts, start, **env_overrides)
    return float(np.linalg.norm(run["ball"][0, -1, 2:]) / speed)


def kick_ball_checks(episodes: int = 300, seed: int = 0, **env_overrides) -> tuple[list[Check], dict]:
    """The ball's bounce, the kick, and random-action episodes of KickBall from its reset distribution (the ball
    uniform in [-1, 1]^2, the robot at the origin facing +x; no distractors in either)."""
    task = "kick_ball"
    checks = [
        Check(task, "ball off the back wall at 2 m/s, speed ratio", bounce(2.0, False, **env_overrides),
              bounce(2.0, True), "rel", 0.25),
        Check(task, "kick at 1.5 m/s, ball speed / robot speed", kick(1.5, False, **env_overrides),
              kick(1.5, True), "rel", 0.25),
    ]
    rng = np.random.default_rng(seed + 2)
    balls = rng.uniform(-1.0, 1.0, (episodes, 2))
    starts = [{"ball_xy": tuple(b)} for b in balls]
    acts = random_actions(episodes, 200, seed + 3)
    ref, ours = reference_runs(acts, starts), ours_runs(acts, starts, **env_overrides)

    def outcome(run):
        ball = run["ball"][..., :2]
        scored = (ball[..., 0] < -5.0) & (np.abs(ball[..., 1]) < 1.0)
        first = np.where(scored.any(axis=1), scored.argmax(axis=1), ball.shape[1] - 1)
        end = ball[np.arange(len(ball)), first]
        return float(np.mean(np.linalg.norm(end - balls, axis=-1))), int(scored.any(axis=1).sum())

    disp_r, goals_r = outcome(ref)
    disp_o, goals_o = outcome(ours)
    checks += [
        Check(task, "random actions, ball displacement, mean", disp_o, disp_r, "rel", 0.25, "m"),
        Check(task, "random actions, success rate (in the reference's 95% interval)", goals_o / episodes,
              goals_r / episodes, "interval", binomial_ci(goals_r, episodes)),
    ]
    return checks, {"episodes": episodes, "goals_reference": goals_r, "goals_ours": goals_o}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sequences", type=int, default=100, help="random-action sequences for the robot's checks")
    p.add_argument("--episodes", type=int, default=300, help="random-action KickBall episodes")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    robot, robot_extra = robot_checks(args.sequences, args.sequences, args.seed)
    # GoalTask's robot: the same model at GoalTask's physics step.
    goal_step = {f: getattr(envs_mjx.make("goal_task").config, f) for f in ("timestep", "n_substeps")}
    goal, goal_extra = robot_checks(args.sequences, args.sequences, args.seed, **goal_step)
    goal = [dataclasses.replace(c, task="robot_goal_task_step") for c in goal]
    # The robot without the camera link's default inertial, for the record (docs/fidelity.md).
    no_cam, _ = robot_checks(args.sequences, args.sequences, args.seed, camera=False, camera_mass=0.0,
                             camera_inertia=0.0)
    ball, ball_extra = kick_ball_checks(args.episodes, args.seed)
    print(format_table("The robot at KickBall's step (MJX) against the wheeled reference (C MuJoCo, 2.5 ms)", robot))
    print()
    print(format_table(f"The robot at GoalTask's step ({goal_step})", goal))
    print()
    print(format_table("The robot without the camera link's inertia, both sides", no_cam))
    print()
    print(format_table("KickBall: the ball, the kick, random episodes", ball))
    command = f"python -m experiments.fidelity.pioneer --sequences {args.sequences} --episodes {args.episodes}"
    path = write_report("pioneer", command, robot + goal + ball,
                        {"robot": robot_extra, "robot_goal_task_step": goal_extra, "kick_ball": ball_extra,
                         "without_camera_link": [c.row() for c in no_cam]})
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()

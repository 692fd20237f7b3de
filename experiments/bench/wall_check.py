"""How far the diff-drive robot gets past the arena's walls when it is driven into them (GoalTask, KickBall).

    python -m experiments.bench.wall_check [--tasks goal_task,kick_ball] [--steps 200] [--speed-batch 256]

Each case puts the robot at a pose and holds one action for `steps` control steps, through the MJX env's own
physics; the distractors and the ball are moved out of the way, so that only the walls (and KickBall's gate) are
in play. All cases of a task run vmapped in one program. Reported per case: the deepest any chassis corner got
past a wall's plane, in m (0 when it never touched one), under the task's settings and, as the peer, under a
physics step of half the length (STEP_VARIANTS), with each one's env steps/s at --speed-batch envs (the price of
the shorter step; 0 skips it). Writes experiments/results/wall_check.json and prints a table.
tests/test_envs.py holds arcs into the walls in KickBall's shared test rollout.
"""

from __future__ import annotations

import argparse
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import envs_mjx
from envs_mjx.base import ASSETS, replace_config
from experiments.bench.common import device_name, stamp, write_json
from experiments.bench.envs import measure


def _geometry() -> tuple[float, np.ndarray]:
    """The walls' distance from the origin (planes x = -WALL, y = +-WALL) and the chassis box's corners in the
    robot frame, read from GoalTask's model (KickBall's walls and robot are the same)."""
    m = mujoco.MjModel.from_xml_path(os.path.join(ASSETS, "goal_task.xml"))
    wall = -float(m.geom("wall_back").pos[0])
    if not (np.isclose(m.geom("wall_left").pos[1], wall) and np.isclose(m.geom("wall_right").pos[1], -wall)):
        raise ValueError("corner_penetration assumes walls at x = -d and y = +-d; goal_task.xml's are not")
    box = m.geom("chassis")
    signs = np.array([[-1, 1], [-1, -1], [1, 1], [1, -1]])
    return wall, (box.pos[:2] + signs * box.size[:2]).astype(np.float32)


WALL, CORNERS = _geometry()

# The peer: the same 10 Hz control with a 12.5 ms physics step. implicitfast integrates the stiff servos' damping,
# which the constraint solver does not see, so a wall pushes back on a robot that is in effect 1 + h kv / m times
# heavier along each servo (5.4x drive, 45x grip at 25 ms): halving h stiffens the walls, at twice the physics.
STEP_VARIANTS = {"as configured": {}, "12.5 ms step": {"timestep": 0.0125, "n_substeps": 8}}

# (name, start (x, y, yaw), action (left, right)). The side cases use the wall at y = +WALL, clear of the gate.
CASES = (
    ("back into the back wall, full speed", (0.0, 0.0, 0.0), (-1.0, -1.0)),
    ("back into the back wall, half speed", (0.0, 0.0, 0.0), (-0.5, -0.5)),
    ("forward into a side wall", (0.0, 0.0, np.pi / 2), (1.0, 1.0)),
    ("forward into the corner", (0.0, 0.0, 2.4), (1.0, 1.0)),
    ("back into a side wall in an arc", (0.0, 5.1, -np.pi / 2), (-1.0, -0.6)),
    ("turning into a side wall", (-2.0, 5.2, 0.0), (0.6, 1.0)),
    # Held arcs from the start that end pressed against a side wall: the servos keep forcing the robot along its
    # circle, the deepest case.
    ("an arc held into a side wall", (0.0, 0.0, 0.0), (1.0, 0.9)),
    ("an arc held backwards into a side wall", (0.0, 0.0, 0.0), (-1.0, -0.95)),
)


def corner_penetration(qpos_xyyaw: np.ndarray) -> np.ndarray:
    """(..., 3) robot poses -> (...) the deepest any chassis corner is past a wall's plane (>= 0)."""
    x, y, yaw = qpos_xyyaw[..., 0:1], qpos_xyyaw[..., 1:2], qpos_xyyaw[..., 2:3]
    c, s = np.cos(yaw), np.sin(yaw)
    cx = x + c * CORNERS[:, 0] - s * CORNERS[:, 1]
    cy = y + s * CORNERS[:, 0] + c * CORNERS[:, 1]
    past = np.maximum.reduce([-WALL - cx, cy - WALL, -WALL - cy])
    return np.maximum(np.max(past, axis=-1), 0.0)


def wall_rollouts(env, starts: np.ndarray, actions: np.ndarray, steps: int) -> np.ndarray:
    """Robot poses (steps, cases, 3) for each case's start pose and held action, through env's physics."""
    data0 = env.reset(jax.random.PRNGKey(0)).pipeline_state
    # Everything but the robot out of reach: distractors (mocap) and, in KickBall, the ball's free joint.
    far = data0.mocap_pos.at[:, :2].add(100.0)
    qpos_rest = data0.qpos.at[3:5].add(100.0) if env.mj_model.nq > 3 else data0.qpos

    @jax.jit
    def run(starts, actions):
        def one(start, action):
            data = data0.replace(qpos=qpos_rest.at[:3].set(start), qvel=jnp.zeros_like(data0.qvel), mocap_pos=far)
            ctrl = env._ctrl(action)

            def body(d, _):
                d = env._physics(d, ctrl)
                return d, d.qpos[:3]

            return jax.lax.scan(body, data, None, length=steps)[1]

        return jax.vmap(one, out_axes=1)(starts, actions)

    return np.asarray(run(jnp.asarray(starts, jnp.float32), jnp.asarray(actions, jnp.float32)))


def check(name: str, steps: int = 200, cases=CASES, **overrides) -> dict[str, float]:
    """Each case's deepest penetration past a wall over `steps` control steps, in m (overrides: env config)."""
    env = envs_mjx.make(name, **overrides)
    starts = np.array([c[1] for c in cases], np.float32)
    actions = np.array([c[2] for c in cases], np.float32)
    poses = wall_rollouts(env, starts, actions, steps)
    depth = corner_penetration(poses).max(axis=0)
    return {c[0]: float(d) for c, d in zip(cases, depth, strict=True)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default="goal_task,kick_ball")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--speed-batch", type=int, default=256, help="envs for the env steps/s of each variant; 0 skips")
    args = p.parse_args(argv)
    if args.steps < 1:
        p.error(f"--steps must be >= 1, got {args.steps}")
    if args.speed_batch < 0:
        p.error(f"--speed-batch must be >= 0, got {args.speed_batch}")
    names = [envs_mjx.canonical_name(t) for t in args.tasks.split(",")]
    results = {}
    for name in names:
        results[name] = {}
        for variant, overrides in STEP_VARIANTS.items():
            config = replace_config(envs_mjx.config_class(name)(), overrides)
            r = results[name][variant] = {
                "penetration_m": check(name, args.steps, **overrides),
                "physics": {f: getattr(config, f) for f in ("timestep", "n_substeps", "integrator")}}
            if args.speed_batch:
                r["env_steps_per_s"] = measure(name, args.speed_batch, args.steps, **overrides)["env_steps_per_s"]
    command = (f"python -m experiments.bench.wall_check --tasks {args.tasks} --steps {args.steps} "
               f"--speed-batch {args.speed_batch}")
    write_json("wall_check.json", {**stamp(), "device": device_name(), "steps": args.steps,
                                   "speed_batch": args.speed_batch, "command": command, "results": results})
    print(f"\nDeepest chassis corner past a wall over {args.steps} control steps (m)")
    cols = [(n, v) for n in names for v in STEP_VARIANTS]
    print(f"{'case':40s} " + " ".join(f"{n + ', ' + v:>26s}" for n, v in cols))
    for case, *_ in CASES:
        print(f"{case:40s} " + " ".join(f"{results[n][v]['penetration_m'][case]:26.3f}" for n, v in cols))
    if args.speed_batch:
        print(f"{f'env steps/s at {args.speed_batch} envs':40s} "
              + " ".join(f"{results[n][v]['env_steps_per_s']:26,.0f}" for n, v in cols))


if __name__ == "__main__":
    main()

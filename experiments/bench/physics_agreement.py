"""How far the fast MJX models drift from the same models under the original solver settings in C MuJoCo.

    python -m experiments.bench.physics_agreement [--tasks ...] [--steps 100] [--episodes 8]

For each task and episode: one initial state (the env's own reset), one sequence of random actions held for
5 steps each, played (a) by the MJX env with its fast settings, (b) by C MuJoCo with the fast settings and
(c) by C MuJoCo with `ORIGINAL_PHYSICS` (the reference). Reported: the largest deviation from (c) over the
episode's first 10 and 25 steps and over all of it, per quantity (arm joints in rad, puck/robot/ball in m).
(a) vs (b) isolates MJX from the settings. For the diff-drive tasks, the robot's path under the fast settings
is also compared with ideal diff-drive kinematics (exact arcs of the commanded twist) over the first 10 steps of
the episodes whose chassis touches nothing in them, and the base's servos are held at a twist in C MuJoCo under
the task's physics and under the 25 ms step shipped before 2026-12-16 (wall_check's STEP_VARIANTS). Writes
experiments/results/physics_agreement.json and prints a table.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import envs_mjx
from envs_mjx.base import replace_config
from envs_mjx.diff_drive import rotate_to_body, wheel_twist
from experiments.bench.common import device_name, stamp, write_json
from experiments.bench.wall_check import STEP_VARIANTS

HOLD = 5


def quantities(name: str, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """The coordinates compared, by task, from qpos (..., nq)."""
    if name == "reacher":
        return {"arm_joints_rad": qpos[..., :7]}
    if name == "pusher":
        return {"arm_joints_rad": qpos[..., :7], "puck_xy_m": qpos[..., 7:9]}
    out = {"robot_xy_m": qpos[..., :2], "robot_yaw_rad": qpos[..., 2:3]}
    if name == "kick_ball":
        out["ball_xy_m"] = qpos[..., 3:5]
    return out


def c_steps(model: mujoco.MjModel, substeps: int, data0, ctrls: np.ndarray):
    """C MuJoCo from data0's qpos, qvel and mocap, each ctrl held `substeps` physics steps: yields the data after
    each control step (the same object, stepped on)."""
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = np.asarray(data0.qpos), np.asarray(data0.qvel)
    d.mocap_pos[:] = np.asarray(data0.mocap_pos)
    mujoco.mj_forward(model, d)
    for ctrl in ctrls:
        d.ctrl[:] = ctrl
        for _ in range(substeps):
            mujoco.mj_step(model, d)
        yield d


def c_rollout(model: mujoco.MjModel, substeps: int, data0, ctrls: np.ndarray) -> np.ndarray:
    return np.stack([d.qpos.copy() for d in c_steps(model, substeps, data0, ctrls)])


def chassis_touches(model: mujoco.MjModel, d: mujoco.MjData) -> bool:
    """Whether the robot's chassis touches anything (a wall, a distractor, the gate, the ball) in d."""
    chassis = model.geom("chassis").id
    return any(chassis in (c.geom1, c.geom2) for c in d.contact[: d.ncon])


def servo_tracking(name: str, v: float = 1.0, omega: float = 1.0, seconds: float = 1.0, **overrides) -> dict:
    """The base's servos against a held twist, in C MuJoCo under the task's physics (overrides: env config), from
    rest at the origin with everything else out of reach: forward speed and yaw rate relative to the command, and
    the lateral (sideways) speed in the body frame, averaged over the second half of the hold."""
    env = envs_mjx.make(name, **overrides)
    model = env.build_model(env.config)
    data0 = mujoco.MjData(model)
    data0.mocap_pos[:, :2] += 100.0
    if model.nq > 3:
        data0.qpos[3:5] += 100.0  # KickBall's ball
    steps = max(int(round(seconds / env.dt)), 2)
    qs = [(d.qpos[:3].copy(), d.qvel[:3].copy())
          for d in c_steps(model, env.config.n_substeps, data0, np.repeat([[v, 0.0, omega]], steps, axis=0))]
    qpos, qvel = (np.asarray(x)[steps // 2:] for x in zip(*qs, strict=True))
    fwd, lat = np.mean(np.asarray(rotate_to_body(jnp.asarray(qvel[:, :2]), jnp.asarray(qpos[:, 2]))), axis=0)
    yaw = np.mean(qvel[:, 2])
    return {"v": v, "omega": omega, "seconds": seconds, "forward_rel_error": float(fwd / v - 1.0),
            "yaw_rate_rel_error": float(yaw / omega - 1.0), "lateral_m_per_s": float(lat)}


def ideal_diff_drive(env, actions: np.ndarray) -> np.ndarray:
    """Exact integration of the commanded (v, omega), one control step at a time, from the origin facing +x."""
    x = y = th = 0.0
    out = []
    for a in actions:
        _, v, w = wheel_twist(jnp.asarray(a), env.config)
        v, w, dt = float(v), float(w), env.dt
        if abs(w) > 1e-9:
            x += v / w * (np.sin(th + w * dt) - np.sin(th))
            y -= v / w * (np.cos(th + w * dt) - np.cos(th))
        else:
            x += v * dt * np.cos(th)
            y += v * dt * np.sin(th)
        th += w * dt
        out.append((x, y, th))
    return np.asarray(out)


def window_max(err: np.ndarray, n: int) -> float:
    return float(np.max(err[:n])) if len(err) else 0.0


def agreement(name: str, steps: int = 100, episodes: int = 8, seed: int = 0) -> dict:
    env = envs_mjx.make(name)
    orig_cfg = replace_config(env.config, env.ORIGINAL_PHYSICS)
    orig_model = env.build_model(orig_cfg)
    fast_model = env.build_model(env.config)
    held = np.repeat(
        np.asarray(jax.random.uniform(jax.random.PRNGKey(seed), (episodes, steps // HOLD + 1, env.action_size),
                                      minval=-1, maxval=1)), HOLD, axis=1)[:, :steps]

    @jax.jit
    def mjx_rollout(key, acts):
        s = env.reset(key)

        def body(st, a):
            st = env.step(st, a)
            return st, (st.pipeline_state.qpos, st.done)

        return s.pipeline_state, jax.lax.scan(body, s, acts)[1]

    ctrl_fn = jax.jit(env._ctrl)
    per_q: dict[str, dict[str, list]] = {}
    ideal_err, free = [], 0
    for ep in range(episodes):
        data0, (q_mjx, done) = mjx_rollout(jax.random.PRNGKey(seed + 1 + ep), jnp.asarray(held[ep]))
        q_mjx, done = np.asarray(q_mjx), np.asarray(done)
        n = int(np.argmax(done > 0)) + 1 if done.any() else steps  # compare up to the episode's end
        ctrls = np.stack([np.asarray(ctrl_fn(jnp.asarray(a))) for a in held[ep, :n]])
        q_orig = c_rollout(orig_model, orig_cfg.n_substeps, data0, ctrls)
        # One C pass under the fast settings gives the path and, for the ideal-path figure, its contacts.
        fast_c_steps = [(d.qpos.copy(), chassis_touches(fast_model, d))
                        for d in c_steps(fast_model, env.config.n_substeps, data0, ctrls)]
        q_fast_c = np.stack([q for q, _ in fast_c_steps])
        touched_10 = any(t for _, t in fast_c_steps[:10])
        ref, fast, fast_c = (quantities(name, q) for q in (q_orig, q_mjx[:n], q_fast_c))
        for k in ref:
            e_mjx = np.max(np.abs(fast[k] - ref[k]), axis=-1)
            e_set = np.max(np.abs(fast_c[k] - ref[k]), axis=-1)
            e_imp = np.max(np.abs(fast[k] - fast_c[k]), axis=-1)
            d = per_q.setdefault(k, {"mjx_vs_original_10": [], "mjx_vs_original_25": [], "mjx_vs_original_all": [],
                                     "c_fast_vs_original_all": [], "mjx_vs_c_fast_all": []})
            d["mjx_vs_original_10"].append(window_max(e_mjx, 10))
            d["mjx_vs_original_25"].append(window_max(e_mjx, 25))
            d["mjx_vs_original_all"].append(window_max(e_mjx, n))
            d["c_fast_vs_original_all"].append(window_max(e_set, n))
            d["mjx_vs_c_fast_all"].append(window_max(e_imp, n))
        if name in ("goal_task", "kick_ball") and not touched_10:
            # The robot's path against ideal kinematics, relative to the distance it drove, over the first 10
            # steps of the episodes whose chassis touches nothing in them (an obstacle stops the real robot, not
            # the ideal one).
            free += 1
            ideal = ideal_diff_drive(env, held[ep, :10])
            path = np.sum(np.linalg.norm(np.diff(np.vstack([[0, 0], ideal[:, :2]]), axis=0), axis=1))
            dev = np.max(np.linalg.norm(q_mjx[:10, :2] - ideal[:, :2], axis=1))
            ideal_err.append(dev / max(path, 1e-6))
    result = {k: {m: float(np.median(v)) for m, v in d.items()} | {"worst_all": float(np.max(d["mjx_vs_original_all"]))}
              for k, d in per_q.items()}
    out = {"quantities": result, "fast": {f: getattr(env.config, f) for f in
                                            ("timestep", "n_substeps", "integrator", "iterations", "ls_iterations")},
           "original": {f: getattr(orig_cfg, f) for f in
                        ("timestep", "n_substeps", "integrator", "iterations", "ls_iterations")},
           "episodes": episodes, "steps": steps}
    if ideal_err:
        out["ideal_diff_drive_rel_error_10_steps"] = {"median": float(np.median(ideal_err)),
                                                      "max": float(np.max(ideal_err)), "episodes": free}
    if name in ("goal_task", "kick_ball"):
        out["servo_tracking"] = {variant: servo_tracking(name, **o) for variant, o in STEP_VARIANTS.items()}
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default=",".join(envs_mjx.NAMES))
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--episodes", type=int, default=8)
    args = p.parse_args(argv)
    results = {}
    for t in args.tasks.split(","):
        name = envs_mjx.canonical_name(t)
        results[name] = agreement(name, args.steps, args.episodes)
    command = (f"python -m experiments.bench.physics_agreement --tasks {args.tasks} --steps {args.steps} "
               f"--episodes {args.episodes}")
    write_json("physics_agreement.json", {**stamp(), "device": device_name(), "command": command,
                                          "results": results})
    print(f"\nMJX fast settings vs C MuJoCo original settings (median over {args.episodes} episodes of max |error|)")
    print(f"{'task':10s} {'quantity':16s} {'<=10 steps':>11s} {'<=25 steps':>11s} {'episode':>9s} {'worst':>8s}"
          f" {'settings only':>14s} {'MJX vs C':>9s}")
    for name, r in results.items():
        for k, m in r["quantities"].items():
            print(f"{name:10s} {k:16s} {m['mjx_vs_original_10']:11.4f} {m['mjx_vs_original_25']:11.4f} "
                  f"{m['mjx_vs_original_all']:9.4f} {m['worst_all']:8.4f} {m['c_fast_vs_original_all']:14.4f} "
                  f"{m['mjx_vs_c_fast_all']:9.4f}")
        if "ideal_diff_drive_rel_error_10_steps" in r:
            e = r["ideal_diff_drive_rel_error_10_steps"]
            print(f"{name:10s} path vs ideal diff-drive (10 steps, {e['episodes']} episodes touching nothing): "
                  f"median {100 * e['median']:.2f}%  max {100 * e['max']:.2f}% of distance driven")
        for variant, t in r.get("servo_tracking", {}).items():
            print(f"{name:10s} servos, v {t['v']} m/s and omega {t['omega']} rad/s held {t['seconds']} s, {variant}: "
                  f"forward {100 * t['forward_rel_error']:+.2f}%, yaw rate {100 * t['yaw_rate_rel_error']:+.2f}%, "
                  f"lateral slip {t['lateral_m_per_s']:.4f} m/s")


if __name__ == "__main__":
    main()

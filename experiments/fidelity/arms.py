"""Reacher's and Pusher's arms against the models the authors' code ran: the same torques, played by our MJX env and
by C MuJoCo on the original MJCF under its own settings.

    python -m experiments.fidelity.arms [--tasks reacher,pusher] [--sequences 20] [--steps 100] [--seed 0]
        [--env-set KEY=VALUE ...]

Each sequence is i.i.d. uniform actions in [-1, 1]^7, one per env step. (a) Our env plays it (jitted, the sequences
batched with vmap, the steps with scan), from its own reset; (b) C MuJoCo plays it on the original XML
(`reference_path('gym_xml', ...)`, its option block as written: Reacher RK4, Pusher Euler with MuJoCo's default
eulerdamp, both 10 ms and 20 solver iterations), with the original's frame skip (Reacher 2, Pusher 4) and its
control, the action times the original's ctrlrange (Reacher 20, Pusher 2), from the same start state. Points are
read where the joint angles are: a step's data holds the positions from before its last integration, so both sides
recompute the kinematics after each env step.

Start states: Reacher, both at rest at qpos 0 (our reset; the goal moves nothing). Pusher, our reset (arm at qpos 0,
arm qvel U(-0.005, 0.005), the puck at (0.60, -0.30) + N(0, 0.025^2) per axis), copied into the original's
coordinates (its puck slides are relative to the object body at (0.45, -0.05)).

Compared at every env step, median and 95th percentile over all steps and sequences:
- Reacher: our `ee` site against the original's end effector as its code computed it, the closed form of
  `get_EE_pos` (hidio/environments/pets_envs/reacher.py) on the original's joint angles. Also reported: against
  the same point from MuJoCo's kinematics of the original (0.16828 along its wrist-roll link). The two differ where
  the original's elbow stands at or past its upper limit 0 (soft limits let it over by a few hundredths of a rad;
  about 5% of the steps here): the closed form's frame after the elbow then loses the upper-arm roll (exactly 0)
  or flips (past 0), by up to 0.34 m. That sets the closed-form p95 even for an exact copy of the physics.
- Pusher: the tips point (our `tips` site; the original's `tips_arm` body's centre of mass, the midpoint of its two
  tip spheres, 0.1 along the wrist-roll link; the original's own `get_body_com('tips_arm')` under mujoco-py 1.5+
  reads that body's origin, the wrist-roll origin) and the puck's xy. Our puck has a real mass (0.1 kg) by
  design: the original's density 1e-5 makes it about 1e-8 kg, which MuJoCo 3 lets the arm pass through (the
  original's puck never moves here); where the scoop meets the puck the two differ by design, so the puck's bound
  is on the median.
- Both: the arm's total mass (the subtree of the shoulder-pan link) and its joint-space inertia matrix.

Writes experiments/results/fidelity_arms.json (or $OUT) and prints one table per task.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import os
import sys
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

import envs_mjx
from envs_mjx.base import ASSETS
from experiments.fidelity.report import Check, format_table, reference_path, write_report
from hidio_jax import config as config_lib
from hidio_jax.train import parse_sets

TASKS = ("reacher", "pusher")
ARM_ROOT = "r_shoulder_pan_link"
# Bounds in m on the per-step point error, and on the arm's total mass (relative).
POINT_MEDIAN, POINT_P95 = 0.03, 0.06
PUCK_MEDIAN = 0.03
MASS_REL = 0.02


@dataclasses.dataclass(frozen=True)
class Original:
    """How the authors' code ran a task's MJCF: the file, its frame skip and the torque per unit of action."""

    xml: str
    frame_skip: int
    ctrl_scale: float


ORIGINALS = {
    "reacher": Original("reacher3d.xml", frame_skip=2, ctrl_scale=20.0),
    "pusher": Original("pusher.xml", frame_skip=4, ctrl_scale=2.0),
}


def reacher_ee(theta: np.ndarray) -> np.ndarray:
    """The original Reacher's end effector from its joint angles (..., >= 6), as its `get_EE_pos` computes it:
    shoulder offset 0.1, upper arm 0.4, forearm 0.321, last segment 0.16828, base at y -0.188; each of the two
    distal segments turns its parent's axis by its flex angle about the parent's perpendicular, rolled by the
    parent's roll. Equal to MuJoCo's kinematics of the arm while the elbow is below 0 (its range is [-2.32, 0])."""
    theta = np.asarray(theta, np.float64)
    t1, t2, t3, t4, t5, t6 = (theta[..., i:i + 1] for i in range(6))
    axis = np.concatenate([np.cos(t2) * np.cos(t1), np.cos(t2) * np.sin(t1), -np.sin(t2)], axis=-1)
    perp = np.concatenate([-np.sin(t1), np.cos(t1), np.zeros_like(t1)], axis=-1)
    end = np.concatenate([0.1 * np.cos(t1) + 0.4 * np.cos(t1) * np.cos(t2),
                          0.1 * np.sin(t1) + 0.4 * np.sin(t1) * np.cos(t2) - 0.188,
                          -0.4 * np.sin(t2)], axis=-1)
    for length, flex, roll in ((0.321, t4, t3), (0.16828, t6, t5)):
        normal = np.cross(axis, perp)
        new_axis = np.cos(flex) * axis + np.sin(flex) * np.sin(roll) * perp - np.sin(flex) * np.cos(roll) * normal
        new_perp = np.cross(new_axis, axis)
        norm = np.linalg.norm(new_perp, axis=-1, keepdims=True)
        # The original keeps the old perpendicular where the flex is exactly 0 (the cross product vanishes).
        new_perp = np.where(norm < 1e-30, perp, new_perp / np.where(norm < 1e-30, 1.0, norm))
        axis, perp, end = new_axis, new_perp, end + length * new_axis
    return end


def arm_mass(model: mujoco.MjModel) -> float:
    return float(model.body_subtreemass[model.body(ARM_ROOT).id])


def our_model(task: str) -> mujoco.MjModel:
    """Our task's MJCF as C MuJoCo compiles it (masses and inertias only; no MJX)."""
    return mujoco.MjModel.from_xml_path(os.path.join(ASSETS, envs_mjx.REGISTRY[task].xml_name))


def original_model(task: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(reference_path("gym_xml", ORIGINALS[task].xml))


def body_masses_rel(ours: mujoco.MjModel, orig: mujoco.MjModel) -> float:
    """The largest |ours / original - 1| of a body's mass over our arm bodies, each original body counted in its
    nearest ancestor that ours names (ours carries the original's jointless gripper links in the wrist roll)."""
    ours_names = {ours.body(b).name for b in range(ours.nbody)}
    hosted: dict[str, float] = {}
    for b in range(1, orig.nbody):
        host = b
        while orig.body(host).name not in ours_names:
            host = int(orig.body_parentid[host])
        hosted[orig.body(host).name] = hosted.get(orig.body(host).name, 0.0) + float(orig.body_mass[b])
    arm = [n for n in hosted if n.startswith("r_")]
    return max(abs(float(ours.body(n).mass[0]) / hosted[n] - 1.0) for n in arm)


def mass_matrix_rel(ours: mujoco.MjModel, orig: mujoco.MjModel, samples: int = 64, seed: int = 0) -> float:
    """The largest difference of the arm's joint-space inertia matrix (armature included), relative to its
    largest entry, over random poses in the joint ranges: the dynamics' view of every mass, centre of mass and
    inertia at once."""
    lo = np.where(orig.jnt_limited[:7], orig.jnt_range[:7, 0], -np.pi)
    hi = np.where(orig.jnt_limited[:7], orig.jnt_range[:7, 1], np.pi)
    worst = 0.0
    for q in np.random.default_rng(seed).uniform(lo, hi, (samples, 7)):
        mats = []
        for m in (ours, orig):
            d = mujoco.MjData(m)
            d.qpos[:7] = q
            mujoco.mj_forward(m, d)
            full = np.zeros((m.nv, m.nv))
            mujoco.mj_fullM(m, d, full)
            mats.append(full[:7, :7])
        worst = max(worst, float(np.max(np.abs(mats[0] - mats[1])) / np.max(np.abs(mats[1]))))
    return worst


def mass_checks(task: str) -> list[Check]:
    """The arm's total mass and its joint-space inertia matrix, ours against the original's (C MuJoCo only); for
    Reacher, whose masses are the original's by construction, also body by body. Pusher's arm has every geom of the
    original's (its tips_arm body's two spheres carried in the wrist roll), so its total is the original's too."""
    ours, orig = our_model(task), original_model(task)
    checks = [Check(task, "arm total mass", arm_mass(ours), arm_mass(orig), "rel", MASS_REL, "kg")]
    if task == "reacher":
        checks.append(Check(task, "body masses, largest |ours/orig - 1|", body_masses_rel(ours, orig), None, "value",
                            MASS_REL))
    checks.append(Check(task, "inertia matrix M(q), largest rel. diff.", mass_matrix_rel(ours, orig), None, "value",
                        MASS_REL))
    return checks


def actions(task: str, sequences: int, steps: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng([seed, TASKS.index(task)])
    return rng.uniform(-1.0, 1.0, (sequences, steps, 7)).astype(np.float32)


def _env_key(overrides: dict) -> tuple:
    return tuple(sorted(overrides.items()))


@functools.cache
def _compiled(task: str, overrides: tuple = ()):
    """Our env and one jitted rollout of a batch of sequences: start state (qpos, qvel) and, per step, the points
    compared (Reacher: the ee site; Pusher: the tips site and the puck's xy) and qpos."""
    env = envs_mjx.make(task, **dict(overrides))
    if task == "reacher":
        ee = env.site_id("ee")

        def points(d):
            return {"ee": d.site_xpos[ee]}
    else:
        tips, puck = env.site_id("tips"), env.body_id("object")

        def points(d):
            return {"tips": d.site_xpos[tips], "puck_xy": d.xpos[puck, :2]}

    def one(key, acts):
        s0 = env.reset(key)

        def body(s, a):
            s = env.step(s, a)
            # A step's data holds the positions of the state before its last substep's integration: the points are
            # compared where the joint angles are.
            d = mjx.kinematics(env.mjx_model, s.pipeline_state)
            return s, {**points(d), "qpos": d.qpos, "nonfinite": s.metrics["nonfinite_physics"]}

        return (s0.pipeline_state.qpos, s0.pipeline_state.qvel), jax.lax.scan(body, s0, acts)[1]

    return env, jax.jit(jax.vmap(one))


def ours_rollout(task: str, acts: np.ndarray, seed: int, **overrides) -> tuple[dict, dict]:
    env, run = _compiled(task, _env_key(overrides))
    keys = jax.random.split(jax.random.PRNGKey(seed), acts.shape[0])
    (qpos0, qvel0), traj = run(keys, jnp.asarray(acts))
    return {"qpos": np.asarray(qpos0), "qvel": np.asarray(qvel0)}, {k: np.asarray(v) for k, v in traj.items()}


def reference_rollout(task: str, start: dict, acts: np.ndarray) -> dict:
    """C MuJoCo on the original XML with its own option block, from our start states."""
    spec = ORIGINALS[task]
    model = original_model(task)
    d = mujoco.MjData(model)
    arm = [model.joint(j).qposadr[0] for j in range(7)]
    arm_v = [model.joint(j).dofadr[0] for j in range(7)]
    out: dict[str, list] = {}
    for s in range(acts.shape[0]):
        mujoco.mj_resetData(model, d)
        d.qpos[arm], d.qvel[arm_v] = start["qpos"][s, :7], start["qvel"][s, :7]
        if task == "pusher":
            origin = model.body("object").pos
            d.qpos[model.joint("obj_slidex").qposadr[0]] = start["qpos"][s, 7] - origin[0]
            d.qpos[model.joint("obj_slidey").qposadr[0]] = start["qpos"][s, 8] - origin[1]
        mujoco.mj_forward(model, d)
        seq: dict[str, list] = {}
        for a in acts[s]:
            d.ctrl[:] = spec.ctrl_scale * a
            for _ in range(spec.frame_skip):
                mujoco.mj_step(model, d)
            mujoco.mj_kinematics(model, d)  # mj_step leaves the positions of the state before its integration
            q = d.qpos[arm].copy()
            seq.setdefault("qpos", []).append(q)
            if task == "reacher":
                wrist = model.body("r_wrist_roll_link").id
                seq.setdefault("ee_kinematic", []).append(d.xpos[wrist] + 0.16828 * d.xmat[wrist].reshape(3, 3)[:, 0])
            else:
                seq.setdefault("tips", []).append(d.xipos[model.body("tips_arm").id].copy())
                seq.setdefault("puck_xy", []).append(d.xpos[model.body("object").id, :2].copy())
        for k, v in seq.items():
            out.setdefault(k, []).append(np.asarray(v))
    ref = {k: np.stack(v) for k, v in out.items()}
    if task == "reacher":
        ref["ee"] = reacher_ee(ref["qpos"])
    return ref


def _stats(err: np.ndarray) -> dict:
    return {"median": float(np.median(err)), "p95": float(np.percentile(err, 95)), "max": float(np.max(err))}


def measure(task: str, sequences: int = 20, steps: int = 100, seed: int = 0, **overrides) -> tuple[list[Check], dict]:
    """The checks and what else the JSON reports (the errors' statistics, settings, timings)."""
    task = envs_mjx.canonical_name(task)
    acts = actions(task, sequences, steps, seed)
    t0 = time.perf_counter()
    start, ours = ours_rollout(task, acts, seed, **overrides)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = reference_rollout(task, start, acts)
    t_ref = time.perf_counter() - t0
    env = _compiled(task, _env_key(overrides))[0]
    checks = mass_checks(task)
    n = f"{sequences} seq x {steps}"
    extra: dict = {"sequences": sequences, "steps": steps, "seed": seed, "env_overrides": overrides,
                   "ours_settings": {f: getattr(env.config, f) for f in
                                     ("timestep", "n_substeps", "integrator", "iterations", "ls_iterations",
                                      "eulerdamp")},
                   "original": dataclasses.asdict(ORIGINALS[task]),
                   "nonfinite_steps": int(np.sum(ours["nonfinite"])),
                   "seconds": {"ours_compile_and_run": t_ours, "original_c": t_ref}}
    if task == "reacher":
        err = np.linalg.norm(ours["ee"] - ref["ee"], axis=-1)
        kin = np.linalg.norm(ours["ee"] - ref["ee_kinematic"], axis=-1)
        closed_vs_kin = np.linalg.norm(ref["ee"] - ref["ee_kinematic"], axis=-1)
        checks += [Check(task, f"ee error median, {n}", float(np.median(err)), None, "value", POINT_MEDIAN, "m"),
                   Check(task, f"ee error p95, {n}", float(np.percentile(err, 95)), None, "value", POINT_P95, "m")]
        extra["ee_error_m"] = _stats(err)
        extra["ee_error_vs_original_kinematics_m"] = _stats(kin)
        extra["original_closed_form_vs_its_kinematics_m"] = _stats(closed_vs_kin)
        extra["original_elbow_at_or_past_0_fraction"] = float(np.mean(ref["qpos"][..., 3] >= 0.0))
    else:
        err = np.linalg.norm(ours["tips"] - ref["tips"], axis=-1)
        puck = np.linalg.norm(ours["puck_xy"] - ref["puck_xy"], axis=-1)
        checks += [Check(task, f"tips error median, {n}", float(np.median(err)), None, "value", POINT_MEDIAN, "m"),
                   Check(task, f"tips error p95, {n}", float(np.percentile(err, 95)), None, "value", POINT_P95, "m"),
                   Check(task, f"puck xy error median, {n}", float(np.median(puck)), None, "value", PUCK_MEDIAN, "m"),
                   Check(task, f"puck xy error p95 (no bound), {n}", float(np.percentile(puck, 95)), None, "value",
                         math.inf, "m")]
        extra["tips_error_m"] = _stats(err)
        extra["puck_xy_error_m"] = _stats(puck)
        puck0 = start["qpos"][:, None, 7:9]  # both start there
        extra["puck_moved_m"] = {who: _stats(np.linalg.norm(traj["puck_xy"] - puck0, axis=-1))
                                 for who, traj in (("ours", ours), ("original", ref))}
    extra["joint_error_rad"] = _stats(np.abs(ours["qpos"][..., :7] - ref["qpos"]))
    return checks, extra


def arm_checks(task: str, sequences: int = 20, steps: int = 100, seed: int = 0) -> list[Check]:
    return measure(task, sequences, steps, seed)[0]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default=",".join(TASKS))
    p.add_argument("--sequences", type=int, default=20)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE",
                   help="an override of our env's config (e.g. integrator=euler), to measure a variant")
    args = p.parse_args(argv)
    raw = parse_sets(args.env_set, "--env-set")
    checks, extra = [], {}
    for t in args.tasks.split(","):
        name = envs_mjx.canonical_name(t)
        # typed by the task's own config fields: a bad key or value is refused, naming the valid ones
        overrides = config_lib.typed_env_overrides(name, raw) if raw else {}
        c, e = measure(name, args.sequences, args.steps, args.seed, **overrides)
        print(format_table(f"\n{name}: ours (MJX) against the original MJCF in C MuJoCo", c))
        checks += c
        extra[name] = e
    command = "python -m experiments.fidelity.arms " + " ".join(argv if argv is not None else sys.argv[1:])
    path = write_report("arms" if not overrides else "arms_variant", command.strip(), checks, {"tasks": extra})
    print(f"\nwrote {path}")
    return checks


if __name__ == "__main__":
    main()
